// Appended to a copy of the viewer's index.html by tests/test_viewer.py and run in headless Chromium
// (--dump-dom): it waits for the first panorama to be drawn, records the viewpoint shown and the
// canvas's pixels; when the page is viewer_click.html it clicks the first neighbour, then takes the
// first R2R path and its next step, recording each; it writes what it saw into a <pre>, id "probe",
// as JSON. Errors are gathered by the head script.
(async () => {
    const wait = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
    const probe = { errors: window.probeErrors, states: [], done: false };
    const out = document.createElement("pre");
    out.id = "probe";
    document.body.appendChild(out);
    const record = () => { out.textContent = JSON.stringify(probe); };
    const state = async () => {
        const canvas = document.querySelector("canvas.panorama");
        let sum = 0, sq = 0, n = 0;
        for (let i = 0; i < 100; i++) {  // drawn: not the uniform grey it starts as
            const px = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
            sum = 0; sq = 0; n = 0;
            for (let k = 0; k < px.length; k += 4) { sum += px[k]; sq += px[k] * px[k]; n++; }
            if (sq / n - (sum / n) ** 2 > 1) break;
            await wait(100);
        }
        const rect = canvas.getBoundingClientRect();
        return { viewpoint: document.getElementById("current").textContent, mean: sum / n,
                 variance: sq / n - (sum / n) ** 2, rect: [rect.left, rect.top, rect.width, rect.height],
                 neighbours: Array.from(document.querySelectorAll("button.neighbour")).map((b) => b.dataset.vp) };
    };
    try {
        probe.states.push(await state());
        record();
        if (location.pathname.endsWith("viewer_click.html")) {
            document.querySelector("button.neighbour").click();
            await wait(300);
            probe.states.push(await state());
            const path = document.getElementById("path");  // the house's first R2R path, then one step along it
            path.value = "0";
            path.dispatchEvent(new Event("change"));
            probe.states.push(await state());
            document.getElementById("next").click();
            probe.states.push(await state());
            probe.step = document.getElementById("step").textContent;
        }
    } catch (err) {
        probe.errors.push(String(err && err.stack || err));
    }
    probe.done = true;
    record();
})();
