// Appended to a copy of `snakemake --report`'s HTML by tests/test_workflow.py and run in headless
// Chromium (--dump-dom): it goes through the rendered report as a reader would (the menu, then each
// category and subcategory of results) and writes what the page showed into a <pre>, id "probe", as
// JSON: the menu's text and, per result row, its label, and what its view button gives: the image
// shown (its size once decoded) or the table behind the download link (its text).
(async () => {
    const wait = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
    const probe = { menu: "", rows: [], errors: [], done: false };
    const out = document.createElement("pre");
    out.id = "probe";
    document.body.appendChild(out);
    const record = () => { out.textContent = JSON.stringify(probe); };  // as it goes: a stall shows where
    record();
    const nav = () => document.querySelector("nav");
    try {
        await wait(1000);
        probe.menu = nav().innerText;
        for (const category of Object.keys(categories)) {
            for (const subcategory of Object.keys(categories[category])) {
                app.setView({ navbarMode: "menu" });  // remount the results list for each subcategory
                await wait(300);
                app.setView({ navbarMode: "subcategory", category: category, subcategory: subcategory });
                await wait(500);
                for (const row of nav().querySelectorAll("tbody tr")) {
                    const cells = Array.from(row.querySelectorAll("td"));
                    const shown = { category: category, subcategory: subcategory,
                                    label: cells.slice(0, -1).map((c) => c.innerText.trim()).join(" ") };
                    probe.rows.push(shown);
                    const button = row.querySelector("a");  // the eye: view the image / download the file
                    const href = button.getAttribute("href");
                    if (href && href.startsWith("data:")) {
                        const bytes = Uint8Array.from(atob(href.split(",")[1]), (c) => c.charCodeAt(0));
                        shown.download = button.getAttribute("download");
                        shown.text = new TextDecoder().decode(bytes);
                    } else {
                        shown.clicked = true;
                        record();
                        button.click();
                        await wait(500);
                        const images = Array.from(document.querySelectorAll("img")).filter((img) => !img.closest("nav"));
                        if (images.length === 1) {  // decoded: its own size (0 x 0 while it is not)
                            for (let i = 0; i < 50 && !(images[0].complete && images[0].naturalWidth); i++) {
                                await wait(100);
                            }
                            shown.image = [images[0].naturalWidth, images[0].naturalHeight];
                        } else {
                            shown.images_shown = images.length;
                        }
                    }
                    record();
                }
            }
        }
    } catch (err) {
        probe.errors.push(String(err && err.stack || err));
    }
    probe.done = true;
    record();
})();
