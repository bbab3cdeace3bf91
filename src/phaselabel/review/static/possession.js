// phaselabel review page: the possession rail (who holds which object when: one lane per object, bars coloured by
// holder) and the marks of handover and bimanual rows (design §4.1). app.js calls render(state) when it builds the
// timelines and update(state, t) on every frame; both read the episode document the server sends
// (`holders`, `objects`, and per row `composition`, `role`, `partner`).
"use strict";

(() => {
  const HOLDER_TITLE = { left: "left arm", right: "right arm", both: "both arms" };
  const ARM_TITLE = { left: "left arm", right: "right arm" };
  const UNNAMED = "unnamed object";

  const el = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = text;
    return e;
  };
  const fmt = (t) => (Math.round(t * 10) / 10).toFixed(1);

  let built = null;  // {lanes: [{name, spans, box, label, marker, segs, shown}], compose: {left: -2, right: -2}}

  // the objects held in the clip, in the document's object order, then other names, then what was held unnamed
  function lanesOf(ep, clip) {
    const held = (ep.holders || []).filter((h) => h.start_s < clip.end_s && h.end_s > clip.start_s);
    const by = new Map();
    for (const h of held) {
      const key = h.object === null || h.object === undefined ? null : h.object;
      if (!by.has(key)) by.set(key, []);
      by.get(key).push(h);
    }
    const names = (ep.objects || []).map((o) => o.name).filter((n) => by.has(n));
    for (const k of by.keys()) if (k !== null && !names.includes(k)) names.push(k);
    if (by.has(null)) names.push(null);
    return names.map((n) => ({ name: n === null ? UNNAMED : n, spans: by.get(n).sort((a, b) => a.start_s - b.start_s) }));
  }

  // the partner row as the labels gave it (corrections may have moved row indices since)
  function partnerOf(ep, row) {
    const p = row && row.partner;
    if (!p) return null;
    const rows = (ep.original || ep.streams)[p.stream] || [];
    return rows[p.index] ? { stream: p.stream, index: p.index, row: rows[p.index] } : null;
  }

  // one line on how the row acts with the other arm, naming the partner row; "" for a row that acts alone
  function composeText(ep, stream, row) {
    if (!row || !row.composition) return "";
    const p = partnerOf(ep, row);
    const other = ARM_TITLE[p ? p.stream : stream === "left" ? "right" : "left"];
    const what = row.object ? `the ${row.object}` : "the object";
    let head;
    if (row.composition === "handover") {
      if (row.role === "give") head = `handover: gives ${what} to the ${other}`;
      else if (row.role === "receive") head = `handover: receives ${what} from the ${other}`;
      else head = `handover of ${what} with the ${other}`;
    } else head = `bimanual: holds ${what} together with the ${other}`;
    if (!p) return head;
    return `${head} (its row ${p.index}: ${p.row.kind}, ${fmt(p.row.start_s)}–${fmt(p.row.end_s)} s)`;
  }

  function markLabel(row) {
    if (row.composition === "bimanual") return "⇉ bimanual";
    return row.role === "give" ? "⇄ gives" : row.role === "receive" ? "⇄ receives" : "⇄ handover";
  }

  function addLegend(ep) {
    const box = document.getElementById("legend");
    if (!box || box.querySelector(".legend-possession")) return;
    const hint = box.querySelector(".legend-hint");
    const add = (cls, text) => {
      const item = el("span", "legend-item legend-possession");
      item.appendChild(el("span", `swatch ${cls}`));
      item.appendChild(document.createTextNode(text));
      box.insertBefore(item, hint);
    };
    add("holder-left", "held by the left arm");
    add("holder-right", "held by the right arm");
    add("holder-both", "held by both");
    add("compose-swatch-handover", "handover row");
    add("compose-swatch-bimanual", "bimanual row");
  }

  function render(state) {
    const ep = state.episode, clip = state.clip;
    const tracks = document.getElementById("tracks");
    for (const old of tracks.querySelectorAll(".track-possession")) old.remove();
    built = { lanes: [], compose: { left: -2, right: -2 } };
    const frac = (t) => Math.max(0, Math.min(1, (t - clip.start_s) / (clip.end_s - clip.start_s)));
    let anchor = tracks.querySelector('.track[data-stream="right"]');
    lanesOf(ep, clip).forEach((lane, k) => {
      const box = el("div", "track track-small track-possession");
      box.dataset.object = lane.name;
      const label = el("div", "track-label");
      label.appendChild(el("span", "hold-object", lane.name));
      label.title = `who holds the ${lane.name}`;
      const now = el("span", "holder-now", "—");
      label.appendChild(now);
      box.appendChild(label);
      const strip = el("div", "lane lane-possession");
      strip.id = `lane-hold-${k}`;
      const segs = lane.spans.map((h) => {
        const start = Math.max(h.start_s, clip.start_s), end = Math.min(h.end_s, clip.end_s);
        const s = el("div", `seg holder-${h.holder}`);
        s.style.left = `${frac(start) * 100}%`;
        s.style.width = `calc(${(frac(end) - frac(start)) * 100}% - 2px)`;
        s.dataset.rowStart = h.start_s;  // a click seeks to the span's start, like a row
        s.dataset.holder = h.holder;
        s.title = `${lane.name}: held by the ${HOLDER_TITLE[h.holder]}, ${fmt(h.start_s)}–${fmt(h.end_s)} s`;
        s.appendChild(el("span", "seg-label", h.holder));
        strip.appendChild(s);
        return s;
      });
      const marker = el("div", "hold-marker");
      strip.appendChild(marker);
      box.appendChild(strip);
      if (anchor) anchor.after(box); else tracks.appendChild(box);
      anchor = box;
      built.lanes.push({ name: lane.name, spans: lane.spans, box, now, marker, segs, shown: undefined });
    });
    let composed = false;
    for (const stream of ["left", "right"]) {
      for (const seg of tracks.querySelectorAll(`#lane-${stream} .seg[data-row]`)) {
        const row = ep.streams[stream][Number(seg.dataset.row)];
        if (!row || !row.composition) continue;
        composed = true;
        seg.classList.add(`compose-${row.composition}`);
        if (row.role) seg.classList.add(`role-${row.role}`);
        seg.dataset.composition = row.composition;
        const p = partnerOf(ep, row);
        if (p) seg.dataset.partner = `${p.stream}:${p.index}`;
        seg.appendChild(el("span", "compose-mark", markLabel(row)));
        seg.title = `${seg.title}\n${composeText(ep, stream, row)}`;
      }
    }
    if (built.lanes.length || composed) addLegend(ep);
  }

  function nowBox(now, cls) {
    let box = now.querySelector(`:scope > .${cls}`);
    if (!box) { box = el("div", cls); now.appendChild(box); }
    return box;
  }

  function update(state, t) {
    if (!built || !state.clip) return;
    const clip = state.clip, ep = state.episode;
    const f = Math.max(0, Math.min(1, (t - clip.start_s) / (clip.end_s - clip.start_s)));
    const holding = [];
    for (const lane of built.lanes) {
      const i = lane.spans.findIndex((h) => h.start_s <= t && t < h.end_s);
      const h = i >= 0 ? lane.spans[i].holder : null;
      lane.marker.style.left = `${f * 100}%`;
      if (h) holding.push(`${lane.name} — ${HOLDER_TITLE[h]}`);
      if (lane.shown === h) continue;
      lane.shown = h;
      lane.now.textContent = h ? HOLDER_TITLE[h] : "—";
      lane.box.dataset.holder = h || "";
      lane.marker.className = `hold-marker${h ? ` holder-${h}` : ""}`;
      lane.segs.forEach((s, k) => s.classList.toggle("current", k === i));
    }
    const now = document.getElementById("now");
    if (!now || !now.dataset.built) return;
    if (built.lanes.length) {
      const text = holding.length ? `Held now: ${holding.join(" · ")}` : "Held now: nothing";
      const box = nowBox(now, "now-holding");
      if (box.textContent !== text) box.textContent = text;
    }
    for (const stream of ["left", "right"]) {
      const row = nowRow(now, stream);
      if (!row) continue;
      const i = state.current[stream];
      const line = nowBox(row, "now-compose");
      if (built.compose[stream] === i && line.dataset.row === String(i)) continue;
      built.compose[stream] = i;
      line.dataset.row = String(i);
      const r = ep.streams[stream][i];
      line.textContent = composeText(ep, stream, r);
      partnerHighlight(ep, stream, r);
    }
  }

  const nowRow = (now, stream) => now.querySelector(`.now-row[data-stream="${stream}"]`);

  // the partner of the current row lights up on the other arm's timeline
  function partnerHighlight(ep, stream, row) {
    const other = stream === "left" ? "right" : "left";
    for (const s of document.querySelectorAll(`#lane-${other} .seg.partner-current`)) s.classList.remove("partner-current");
    const p = partnerOf(ep, row);
    if (!p) return;
    const mid = (p.row.start_s + p.row.end_s) / 2;
    const i = ep.streams[p.stream].findIndex((r) => r.start_s <= mid && mid < r.end_s);
    const seg = document.querySelector(`#lane-${p.stream} .seg[data-row="${i}"]`);
    if (seg) seg.classList.add("partner-current");
  }

  window.phaselabelPossession = { render, update, composeText };
})();
