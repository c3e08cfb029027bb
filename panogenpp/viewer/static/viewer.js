// The environments viewer (panogenpp/viewer): a canvas-2D equirect -> perspective renderer and the
// page's navigation. Offline: data.js sets window.VIEWER_DATA; each panorama is a script
// (panoramas/{set}/{scan}/{viewpoint}.js) that calls viewerPanorama with its JPEG as a data: URL,
// because a canvas may not read the pixels of an image loaded from file://.
// Angles follow FORMATS.md section 3: heading from world +y, growing to the right; elevation up;
// a panorama's centre column is heading 0, its top row straight up.
"use strict";

const DATA = window.VIEWER_DATA;
const CANVAS_W = 400, CANVAS_H = 260, VFOV = 75;  // degrees
const MAX_ELEVATION = 60;  // the views cover about -60..+60 degrees; beyond is grey
const view = { scan: null, vp: null, heading: 0, elevation: 0, viewsSet: "original", path: null, step: 0 };
const pixels = {};  // "set/scan/vp" -> ImageData of the panorama, once decoded
const requested = new Set();
const $ = (id) => document.getElementById(id);

function viewerPanorama(key, url) {  // called by a panorama's script
    const img = new Image();
    img.onload = () => {
        const c = document.createElement("canvas");
        c.width = img.width;
        c.height = img.height;
        const ctx = c.getContext("2d");
        ctx.drawImage(img, 0, 0);
        pixels[key] = ctx.getImageData(0, 0, img.width, img.height);
        render();
    };
    img.src = url;
}
window.viewerPanorama = viewerPanorama;

function requestPanorama(key) {
    if (requested.has(key)) return;
    requested.add(key);
    const s = document.createElement("script");
    s.src = "panoramas/" + key + ".js";
    document.body.appendChild(s);
}

function drawPerspective(canvas, pano) {
    const ctx = canvas.getContext("2d");
    const out = ctx.createImageData(canvas.width, canvas.height);
    const W = canvas.width, H = canvas.height, PW = pano.width, PH = pano.height, src = pano.data;
    const h = view.heading * Math.PI / 180, e = view.elevation * Math.PI / 180;
    const t = Math.tan(VFOV * Math.PI / 360);
    // the camera's axes in the panorama's (forward = heading 0, right, up) frame
    const f = [Math.cos(h) * Math.cos(e), Math.sin(h) * Math.cos(e), Math.sin(e)];
    const r = [-Math.sin(h), Math.cos(h), 0];
    const u = [-Math.cos(h) * Math.sin(e), -Math.sin(h) * Math.sin(e), Math.cos(e)];
    let o = 0;
    for (let j = 0; j < H; j++) {
        const y = (1 - 2 * (j + 0.5) / H) * t;
        for (let i = 0; i < W; i++) {
            const x = (2 * (i + 0.5) / W - 1) * (W / H) * t;
            const df = f[0] + x * r[0] + y * u[0], dr = f[1] + x * r[1] + y * u[1], du = f[2] + y * u[2];
            const lon = Math.atan2(dr, df), lat = Math.atan2(du, Math.hypot(dr, df));
            // bilinear between pixel centres: columns wrap around, rows stop at the poles
            const cx = (lon + Math.PI) / (2 * Math.PI) * PW - 0.5, cy = (Math.PI / 2 - lat) / Math.PI * PH - 0.5;
            const x0 = Math.floor(cx), y0 = Math.floor(cy), ax = cx - x0, ay = cy - y0;
            const c0 = (x0 + PW) % PW, c1 = (x0 + 1) % PW;
            const r0 = Math.max(0, y0) * PW, r1 = Math.min(PH - 1, y0 + 1) * PW;
            const k00 = (r0 + c0) * 4, k01 = (r0 + c1) * 4, k10 = (r1 + c0) * 4, k11 = (r1 + c1) * 4;
            for (let c = 0; c < 3; c++) {
                const top = src[k00 + c] + ax * (src[k01 + c] - src[k00 + c]);
                const bottom = src[k10 + c] + ax * (src[k11 + c] - src[k10 + c]);
                out.data[o + c] = top + ay * (bottom - top);
            }
            out.data[o + 3] = 255;
            o += 4;
        }
    }
    ctx.putImageData(out, 0, 0);
}

function render() {
    for (const canvas of document.querySelectorAll("canvas.panorama")) {
        const key = canvas.dataset.set + "/" + view.scan + "/" + view.vp;
        const ctx = canvas.getContext("2d");
        if (canvas.dataset.present !== "yes") {
            ctx.fillStyle = "#808080";
            ctx.fillRect(0, 0, canvas.width, canvas.height);
            ctx.fillStyle = "#fff";
            ctx.fillText("not generated at this viewpoint", 12, canvas.height / 2);
        } else if (pixels[key]) {
            drawPerspective(canvas, pixels[key]);
        }
    }
}

function option(select, value, text) {
    const o = document.createElement("option");
    o.value = value;
    o.textContent = text;
    select.appendChild(o);
}

function show(scan, vp, heading) {  // go to a viewpoint; heading: look along the step that reached it
    const entry = DATA.scans[scan];
    view.scan = scan;
    view.vp = vp in entry.viewpoints ? vp : Object.keys(entry.viewpoints)[0];
    if (heading !== undefined) view.heading = heading;
    const info = entry.viewpoints[view.vp];
    $("scan").value = scan;
    const vpSelect = $("viewpoint");
    vpSelect.replaceChildren();
    for (const id of Object.keys(entry.viewpoints)) option(vpSelect, id, id);
    vpSelect.value = view.vp;
    $("current").textContent = view.vp;
    history.replaceState(null, "", "#" + scan + "/" + view.vp);

    const panos = $("panoramas");
    panos.replaceChildren();
    for (const s of DATA.sets) {
        const fig = document.createElement("figure");
        const cap = document.createElement("figcaption");
        cap.textContent = s.label;
        const canvas = document.createElement("canvas");
        canvas.className = "panorama";
        canvas.width = CANVAS_W;
        canvas.height = CANVAS_H;
        canvas.dataset.set = s.id;
        canvas.dataset.present = info.sets.includes(s.id) ? "yes" : "no";
        fig.append(cap, canvas);
        panos.appendChild(fig);
        if (info.sets.includes(s.id)) requestPanorama(s.id + "/" + scan + "/" + view.vp);
    }

    const nb = $("neighbours");
    nb.replaceChildren();
    for (const n of info.neighbours) {
        const b = document.createElement("button");
        b.className = "neighbour";
        b.dataset.vp = n.id;
        b.textContent = n.id + " (" + Math.round(n.heading) + "\u00b0)";
        b.onclick = () => show(view.scan, n.id, n.heading);
        nb.appendChild(b);
    }
    if (!info.neighbours.length) nb.textContent = "none";

    const vs = $("views-set");
    if (!info.sets.includes(view.viewsSet)) view.viewsSet = "original";
    vs.replaceChildren();
    for (const s of DATA.sets) if (info.sets.includes(s.id)) option(vs, s.id, s.label);
    vs.value = view.viewsSet;
    showViews(info);
    showPath();
    render();
}

function showViews(info) {
    const grid = $("views");
    grid.replaceChildren();
    const sheet = "views/" + view.viewsSet + "/" + view.scan + "/" + view.vp + ".jpg";
    for (let row = 2; row >= 0; row--) {  // elevation +30 on top; view ix = row * 12 + heading index
        for (let k = 0; k < 12; k++) {
            const ix = row * 12 + k;
            const cell = document.createElement("div");
            cell.className = "view";
            const img = document.createElement("div");
            img.style.backgroundImage = "url('" + sheet + "')";
            img.style.backgroundSize = "1200% 300%";
            img.style.backgroundPosition = (k * 100 / 11) + "% " + ((2 - row) * 50) + "%";
            const text = document.createElement("span");
            text.textContent = ix + ": " + (info.captions ? info.captions[ix] : "(no caption: scan not captioned)");
            cell.append(img, text);
            cell.onclick = () => { view.heading = k * 30; view.elevation = (row - 1) * 30; render(); };
            grid.appendChild(cell);
        }
    }
}

function showPath() {  // the chosen R2R path: where the current viewpoint is on it
    const paths = DATA.scans[view.scan].paths, p = paths[view.path];
    $("prev").disabled = $("next").disabled = !p;
    if (!p) {
        $("step").textContent = paths.length ? "" : "(no R2R path in this house)";
        $("instruction").textContent = "";
        return;
    }
    const at = p.path.indexOf(view.vp);
    if (at >= 0) view.step = at;
    $("step").textContent = at >= 0 ? "step " + (at + 1) + " of " + p.path.length : "(off the path)";
    $("instruction").textContent = p.instruction;
}

function stepPath(delta) {
    const p = DATA.scans[view.scan].paths[view.path];
    const k = Math.max(0, Math.min(p.path.length - 1, view.step + delta));
    const entry = DATA.scans[view.scan].viewpoints[p.path[view.step]];
    const n = entry && entry.neighbours.find((x) => x.id === p.path[k]);
    view.step = k;
    show(view.scan, p.path[k], n ? n.heading : undefined);
}

function fillPaths() {
    const select = $("path");
    select.replaceChildren();
    option(select, "", "(none)");
    DATA.scans[view.scan].paths.forEach((p, k) =>
        option(select, k, p.split + " " + p.path_id + " (" + p.path.length + " viewpoints)"));
    view.path = null;
}

function setup() {
    $("note").textContent = DATA.note;
    for (const scan of Object.keys(DATA.scans)) option($("scan"), scan, scan + " (" + DATA.scans[scan].split + ")");
    $("scan").onchange = () => { view.scan = $("scan").value; fillPaths(); show(view.scan, null); };
    $("viewpoint").onchange = () => show(view.scan, $("viewpoint").value);
    $("path").onchange = () => {
        view.path = $("path").value === "" ? null : Number($("path").value);
        if (view.path !== null) { view.step = 0; show(view.scan, DATA.scans[view.scan].paths[view.path].path[0]); }
        else showPath();
    };
    $("prev").onclick = () => stepPath(-1);
    $("next").onclick = () => stepPath(1);
    $("views-set").onchange = () => {
        view.viewsSet = $("views-set").value;
        showViews(DATA.scans[view.scan].viewpoints[view.vp]);
    };
    let drag = null;
    const panos = $("panoramas");
    panos.addEventListener("pointerdown", (ev) => {
        if (ev.target.tagName !== "CANVAS") return;
        drag = { x: ev.clientX, y: ev.clientY, heading: view.heading, elevation: view.elevation };
        ev.target.setPointerCapture(ev.pointerId);
    });
    panos.addEventListener("pointermove", (ev) => {
        if (!drag) return;
        const perPixel = VFOV / CANVAS_H;  // degrees per pixel: drag the scene along
        view.heading = ((drag.heading - (ev.clientX - drag.x) * perPixel) % 360 + 360) % 360;
        const elevation = drag.elevation + (ev.clientY - drag.y) * perPixel;
        view.elevation = Math.max(-MAX_ELEVATION, Math.min(MAX_ELEVATION, elevation));
        render();
    });
    panos.addEventListener("pointerup", () => { drag = null; });
    const [scan, vp] = decodeURIComponent(location.hash.slice(1)).split("/");
    view.scan = scan in DATA.scans ? scan : Object.keys(DATA.scans)[0];
    fillPaths();
    show(view.scan, vp);
}

setup();
