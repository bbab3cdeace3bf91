// phaselabel review page: plain JavaScript, no build step, no network beyond this server.
"use strict";

(() => {
  const QUESTIONS = [
    { id: "time", title: "Time divisions", stream: null,
      text: "Do the row boundaries divide the motion fairly?" },
    { id: "left", title: "Left arm", stream: "left",
      text: "Does each active left-arm row describe the action and its target correctly?" },
    { id: "right", title: "Right arm", stream: "right",
      text: "Does each active right-arm row describe the action and its target correctly?" },
    { id: "base", title: "Robot body", stream: "base",
      text: "Does each active robot-body row describe the movement and its destination correctly?" },
  ];
  const CHOICES = [
    { id: "fair", label: "Fair", key: "f" },
    { id: "not_fair", label: "Not fair", key: "n" },
    { id: "cannot_judge", label: "Cannot judge", key: "c" },
  ];
  const STREAMS = [
    { id: "left", title: "Left arm" },
    { id: "right", title: "Right arm" },
    { id: "base", title: "Robot body" },
  ];
  const PROFILE_LABELS = {
    none: "None", some: "Some", regular: "Regular", no: "No", yes: "Yes",
  };
  const SYNC_TOLERANCE_S = 0.2;
  const RETRY_MAX_MS = 10000;
  const HANDED_CHECK_MS = 30000;  // how often the page asks for clips handed to this reviewer, ms

  const $ = (id) => document.getElementById(id);
  const el = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = text;
    return e;
  };
  const fmt = (t) => (Math.round(t * 10) / 10).toFixed(1);

  const state = {
    study: null,
    reviewer: null,
    clips: [],
    pos: 0,
    clip: null,
    episode: null,
    episodes: {},
    answers: {},
    activeQ: null,
    focusStream: "left",
    loop: null,
    player: null,
    current: { left: -1, right: -1, base: -1 },
    retryMs: 1000,
    flushing: false,
    retryTimer: null,
    corr: null,       // this episode's corrections: {episode, entries, result}
    selected: null,   // the row corrections act on: {stream, row}
  };
  const PC = window.PhaselabelCorrections;
  window.review = state;  // for tests and curious reviewers

  // ------------------------------------------------------------------ server
  async function api(method, path, body) {
    const opts = { method, headers: {}, credentials: "same-origin" };
    if (body !== undefined) {
      opts.headers["Content-Type"] = "application/json";
      opts.body = JSON.stringify(body);
    }
    const res = await fetch(path, opts);
    let data = null;
    try { data = await res.json(); } catch (_) { data = null; }
    if (!res.ok) {
      const err = new Error((data && data.error) || `${method} ${path}: HTTP ${res.status}`);
      err.status = res.status;
      throw err;
    }
    return data;
  }

  function toast(message, kind) {
    const t = $("toast");
    t.textContent = message;
    t.dataset.kind = kind || "info";
    t.hidden = false;
    clearTimeout(toast.timer);
    toast.timer = setTimeout(() => { t.hidden = true; }, 4000);
  }

  // ------------------------------------------------------------------ unsent answers (kept in localStorage)
  const pendingKey = () => `phaselabel.review.pending.${state.reviewer.reviewer_id}`;
  function loadPending() {
    try { return JSON.parse(localStorage.getItem(pendingKey()) || "{}"); } catch (_) { return {}; }
  }
  function savePending(p) { localStorage.setItem(pendingKey(), JSON.stringify(p)); }
  function dropPending(clipId, clientId) {  // unless the clip was answered again since
    const p = loadPending();
    if (p[clipId] && p[clipId].client_id === clientId) delete p[clipId];
    savePending(p);
  }
  function newClientId() {
    if (window.crypto && crypto.randomUUID) return crypto.randomUUID();
    return `${Date.now()}-${Math.random().toString(16).slice(2)}`;
  }

  function queueAnswers(clipId, answers) {
    delete prefetched.answers[clipId];
    const p = loadPending();
    const entry = p[clipId] || { answers: {} };
    Object.assign(entry.answers, answers);
    entry.client_id = newClientId();
    p[clipId] = entry;
    savePending(p);
    showSaveState();
    flush();
  }

  function showSaveState(error) {
    const n = Object.keys(loadPending()).length;
    const k = loadCorrQueue().length;
    const what = [n ? `${n} clip(s)` : "", k ? `${k} correction(s)` : ""].filter(Boolean).join(" and ");
    const box = $("save-status");
    if (error) {
      box.dataset.state = "error";
      $("save-text").textContent = `${what} unsent — retrying`;
    } else if (n + k > 0) {
      box.dataset.state = "pending";
      $("save-text").textContent = `saving ${what}…`;
    } else {
      box.dataset.state = "saved";
      $("save-text").textContent = "all answers and corrections saved";
    }
  }

  // ------------------------------------------------------------------ unsent corrections (kept in localStorage, in order)
  const corrKey = () => `phaselabel.review.corrections.${state.reviewer.reviewer_id}`;
  function loadCorrQueue() {
    if (!state.reviewer) return [];
    try { return JSON.parse(localStorage.getItem(corrKey()) || "[]"); } catch (_) { return []; }
  }
  function saveCorrQueue(q) { localStorage.setItem(corrKey(), JSON.stringify(q)); }
  function queueCorrection(e, expect) {
    delete prefetched.corrections[state.episode.episode_index];
    const q = loadCorrQueue();
    q.push({
      episode_index: state.episode.episode_index,
      body: {
        reviewer_id: state.reviewer.reviewer_id, clip_id: state.clip.clip_id, stream: e.stream,
        row: e.row_index, action: e.action, payload: e.payload, client_id: e.client_id,
        ...(expect ? { expect } : {}),
      },
    });
    saveCorrQueue(q);
    showSaveState();
    flush();
  }
  function dropCorrection(clientId) { saveCorrQueue(loadCorrQueue().filter((x) => x.body.client_id !== clientId)); }

  async function flush() {
    if (state.flushing) return;
    state.flushing = true;
    clearTimeout(state.retryTimer);
    let failed = false;
    try {
      for (const [clipId, entry] of Object.entries(loadPending())) {
        try {
          const res = await api("POST", "/api/answers", {
            reviewer_id: state.reviewer.reviewer_id, clip_id: clipId,
            answers: entry.answers, client_id: entry.client_id,
          });
          dropPending(clipId, entry.client_id);
          updateClipProgress(clipId, res.answers);
        } catch (err) {
          if (err.status && err.status >= 400 && err.status < 500) {
            // the server will never take this one: drop it and say why
            dropPending(clipId, entry.client_id);
            toast(`answer for ${clipId} not saved: ${err.message}`, "error");
          } else {
            failed = true;
            break;
          }
        }
      }
      let refused = false;
      for (const item of failed ? [] : loadCorrQueue()) {
        try {
          await api("POST", "/api/corrections", item.body);
          dropCorrection(item.body.client_id);
        } catch (err) {
          if (err.status && err.status >= 400 && err.status < 500) {
            dropCorrection(item.body.client_id);  // never taken: the page reloads the server's rows below
            toast(`correction not saved: ${err.message}`, "error");
            refused = true;
          } else {
            failed = true;
            break;
          }
        }
      }
      if (refused && state.episode) await loadCorrections(state.episode, true);
    } finally {
      state.flushing = false;
    }
    if (failed) {
      showSaveState(true);
      state.retryTimer = setTimeout(flush, state.retryMs);
      state.retryMs = Math.min(RETRY_MAX_MS, state.retryMs * 2);
    } else {
      state.retryMs = 1000;
      showSaveState(false);
      if (Object.keys(loadPending()).length || loadCorrQueue().length) flush();
    }
  }
  window.addEventListener("online", () => { state.retryMs = 1000; flush(); });

  // ------------------------------------------------------------------ the player (head video is the clock)
  function makePlayer(head, wrists, fps) {
    const hasVideo = !!head.src;
    let vTime = 0, vPaused = true, vRate = 1, vLast = 0;
    const p = {
      get time() {
        if (hasVideo) return head.currentTime;
        if (!vPaused) { const now = performance.now(); vTime += (now - vLast) / 1000 * vRate; vLast = now; }
        return vTime;
      },
      get paused() { return hasVideo ? head.paused : vPaused; },
      seek(t) {
        if (hasVideo) { head.currentTime = t; for (const w of wrists) w.currentTime = t; }
        else { vTime = t; vLast = performance.now(); }
      },
      play() {
        if (hasVideo) {
          head.play().catch(() => {});
          for (const w of wrists) w.play().catch(() => {});
        } else { vPaused = false; vLast = performance.now(); }
      },
      pause() {
        if (hasVideo) { head.pause(); for (const w of wrists) w.pause(); }
        else { p.time; vPaused = true; }
      },
      set rate(r) { vRate = r; head.playbackRate = r; for (const w of wrists) w.playbackRate = r; },
      get rate() { return vRate; },
      sync() {
        if (!hasVideo) return;
        for (const w of wrists) {
          if (w.readyState < 1) continue;
          if (Math.abs(w.currentTime - head.currentTime) > SYNC_TOLERANCE_S) w.currentTime = head.currentTime;
          if (head.paused !== w.paused) { if (head.paused) w.pause(); else w.play().catch(() => {}); }
        }
      },
      frame: 1 / (fps || 15),
    };
    return p;
  }

  // ------------------------------------------------------------------ rendering
  const frac = (t) => (t - state.clip.start_s) / (state.clip.end_s - state.clip.start_s);
  const pct = (t) => `${Math.max(0, Math.min(1, frac(t))) * 100}%`;

  const inClip = (r) => r.start_s < state.clip.end_s && r.end_s > state.clip.start_s;

  function rowsInClip(stream) {
    return state.episode.streams[stream].map((r, i) => ({ ...r, i })).filter(inClip);
  }

  function rowLabel(r) {
    if (r.kind === "idle") return "idle";
    const words = [r.verb && r.verb !== r.kind ? r.verb : null, r.object].filter(Boolean).join(" ");
    return words ? `${r.kind} · ${words}` : r.kind;
  }

  // a span (row, phase or reference annotation) cut to the clip; data-row-start keeps its own start
  function segment(lane, r, cls, label, title) {
    const start = Math.max(r.start_s, state.clip.start_s), end = Math.min(r.end_s, state.clip.end_s);
    const s = el("div", `seg ${cls}`);
    s.style.left = pct(start);
    s.style.width = `calc(${(Math.min(1, frac(end)) - Math.max(0, frac(start))) * 100}% - 2px)`;
    s.dataset.start = start;
    s.dataset.end = end;
    s.dataset.rowStart = r.start_s;
    s.title = title;
    s.appendChild(el("span", "seg-label", label));
    lane.appendChild(s);
    return s;
  }

  function renderTimeline() {
    const tracks = $("tracks");
    tracks.textContent = "";
    const c = state.clip;
    for (const s of STREAMS) {
      const row = el("div", "track");
      row.dataset.stream = s.id;
      const label = el("div", "track-label", s.title);
      if (c.idle[s.id]) label.appendChild(el("span", "idle-tag", "idle"));
      row.appendChild(label);
      const lane = el("div", "lane");
      lane.id = `lane-${s.id}`;
      const all = state.episode.streams[s.id];
      const changed = new Set(state.corr && state.corr.result ? state.corr.result.changed[s.id] : []);
      for (const r of rowsInClip(s.id)) {
        const low = isLow(r) && !changed.has(r.i);
        const lines = [`${r.kind}: ${r.description}`, `${fmt(r.start_s)}–${fmt(r.end_s)} s (frames ${r.start_frame}–${r.end_frame})`];
        if (r.confidence !== null && r.confidence !== undefined) lines.push(confidenceText(r));
        if (changed.has(r.i)) lines.push("corrected by you");
        if (r.review_flag) lines.push(`marked ${r.review_flag}`);
        const cls = [`kind-${r.kind}`, changed.has(r.i) ? "corrected" : "", low ? "low-conf" : "",
          r.review_flag ? `flag-${r.review_flag}` : ""].filter(Boolean).join(" ");
        const seg = segment(lane, r, cls, rowLabel(r), lines.join("\n"));
        seg.dataset.row = r.i;
        seg.dataset.stream = s.id;
        seg.dataset.rowEnd = r.end_s;
        if (changed.has(r.i)) seg.dataset.corrected = "1";
        if (low) seg.appendChild(el("span", "conf-mark", "?"));
        if (r.review_flag) seg.appendChild(el("span", "flag-mark", r.review_flag === "wrong" ? "✗" : "~"));
        const sel = state.selected;
        if (sel && sel.stream === s.id && sel.row === r.i) seg.classList.add("selected");
        // boundary handles: an edge inside the clip that a neighbour shares (the episode's ends stay put)
        if (r.i > 0 && r.start_s >= c.start_s) addEdge(seg, s.id, r.i, "start");
        if (r.i < all.length - 1 && r.end_s <= c.end_s) addEdge(seg, s.id, r.i, "end");
      }
      if (s.id !== "base") {
        for (const e of state.episode.events.filter((e) => e.arm === s.id && e.t_s >= c.start_s && e.t_s < c.end_s)) {
          const tick = el("div", `event event-${e.kind}`);
          tick.style.left = pct(e.t_s);
          tick.title = `gripper ${e.kind} at ${fmt(e.t_s)} s`;
          lane.appendChild(tick);
        }
      }
      row.appendChild(lane);
      tracks.appendChild(row);
    }
    const smallLane = (title, id) => {
      const row = el("div", "track track-small");
      row.appendChild(el("div", "track-label", title));
      const lane = el("div", "lane");
      lane.id = id;
      row.appendChild(lane);
      tracks.appendChild(row);
      return lane;
    };
    const phaseLane = smallLane("Phases", "lane-phases");
    for (const ph of state.episode.phases.filter(inClip)) {
      segment(phaseLane, ph, `phase-${ph.label}`, ph.label,
        `phase ${ph.index}: ${ph.label} ${(ph.context || []).join(", ")}`);
    }
    const refs = state.episode.reference.filter((r) => r.level !== "task" && inClip(r));
    if (refs.length) {
      const refLane = smallLane("Reference", "lane-reference");
      for (const r of refs) segment(refLane, r, "ref", r.text, `${r.level}: ${r.text}`);
    }
    const axis = $("axis");
    axis.textContent = "";
    state.still = stillSpans();
    for (const [a, b] of state.still) {
      const band = el("div", "still-band");
      band.style.left = pct(a);
      band.style.width = `${(frac(b) - frac(a)) * 100}%`;
      band.title = `${fmt(a)}–${fmt(b)} s: every stream idle, played ${state.study.playback.still_speed}× faster`;
      axis.appendChild(band);
    }
    const span = c.end_s - c.start_s;
    const step = span > 60 ? 10 : span > 25 ? 5 : span > 8 ? 2 : 1;
    for (let t = Math.ceil(c.start_s / step) * step; t <= c.end_s + 1e-6; t += step) {
      const tick = el("div", "tick", `${t}s`);
      tick.style.left = pct(t);
      axis.appendChild(tick);
    }
    state.current = { left: -1, right: -1, base: -1 };
    if (window.phaselabelPossession) window.phaselabelPossession.render(state);  // possession.js
    renderSelection();
  }

  const isLow = (r) => r.confidence !== null && r.confidence !== undefined && r.confidence < state.study.low_confidence;
  function confidenceText(r) {
    const reasons = (r.confidence_reasons || []).join("; ");
    return `confidence ${r.confidence.toFixed(2)}${reasons ? `: ${reasons}` : ""}`;
  }

  function renderQuestions() {
    const box = $("questions");
    box.textContent = "";
    const hidden = new Set(state.clip.hidden);
    for (const [n, q] of QUESTIONS.entries()) {
      if (hidden.has(q.id)) continue;
      const card = el("div", "question");
      card.dataset.question = q.id;
      card.addEventListener("click", () => setActive(q.id));
      const head = el("div", "q-head");
      head.appendChild(el("kbd", "q-key", String(n + 1)));
      head.appendChild(el("span", "q-title", q.title));
      card.appendChild(head);
      card.appendChild(el("div", "q-text", q.text));
      const row = el("div", "choices");
      for (const ch of CHOICES) {
        const b = el("button", `choice choice-${ch.id}`);
        b.type = "button";
        b.dataset.answer = ch.id;
        b.appendChild(el("span", null, ch.label));
        b.appendChild(el("kbd", null, ch.key.toUpperCase()));
        b.addEventListener("click", (ev) => { ev.stopPropagation(); answer(q.id, ch.id); });
        row.appendChild(b);
      }
      card.appendChild(row);
      box.appendChild(card);
    }
    const notAsked = QUESTIONS.filter((q) => hidden.has(q.id)).map((q) => q.title);
    $("not-asked").textContent = notAsked.length
      ? `Not asked here (stream idle in this clip): ${notAsked.join(", ")}` : "";
    if (!visibleQuestions().length) {
      $("questions").appendChild(el("div", "q-none", "Nothing moves in this clip: no question. Go on to the next clip."));
    }
    showAnswers();
    const firstOpen = visibleQuestions().find((q) => !state.answers[q]) || visibleQuestions()[0] || null;
    setActive(firstOpen);
  }

  const visibleQuestions = () => QUESTIONS.map((q) => q.id).filter((q) => !state.clip.hidden.includes(q));

  function showAnswers() {
    for (const card of document.querySelectorAll(".question")) {
      const a = state.answers[card.dataset.question];
      card.classList.toggle("answered", !!a);
      for (const b of card.querySelectorAll(".choice")) b.classList.toggle("selected", b.dataset.answer === a);
    }
  }

  function setActive(q) {
    markActive(q);
    const stream = QUESTIONS.find((x) => x.id === q);
    if (stream && stream.stream) setFocus(stream.stream);
  }

  function markActive(q) {  // the question F / N / C answer, leaving the focused stream as it is
    state.activeQ = q;
    for (const card of document.querySelectorAll(".question")) card.classList.toggle("active", card.dataset.question === q);
  }

  function setFocus(stream) {
    state.focusStream = stream;
    for (const t of document.querySelectorAll(".track")) t.classList.toggle("focused", t.dataset.stream === stream);
  }

  function answer(q, a) {
    if (!visibleQuestions().includes(q)) return;
    state.answers[q] = a;
    showAnswers();
    queueAnswers(state.clip.clip_id, { [q]: a });
    const vis = visibleQuestions();
    const next = vis.slice(vis.indexOf(q) + 1).concat(vis).find((x) => !state.answers[x]);
    setActive(next || q);
    renderProgress();
  }

  function updateClipProgress(clipId, stored) {
    const c = state.clips.find((x) => x.clip_id === clipId);
    if (!c) return;
    c.answered = Object.values(stored).filter((a) => a !== "not_applicable").length;
    renderProgress();
  }

  function renderProgress() {
    const pending = loadPending();
    const answered = state.clips.map((c) => localDone(c, pending));
    const done = state.clips.filter((c, i) => answered[i] >= c.n_questions).length;
    $("progress-text").textContent = `Clip ${state.pos + 1} of ${state.clips.length} · ${done} done`;
    const strip = $("clip-strip");
    if (strip.children.length !== state.clips.length) {
      strip.textContent = "";
      state.clips.forEach((c, i) => {
        const d = el("button", "pip");
        d.type = "button";
        d.title = `clip ${i + 1}: episode ${c.episode_index}, ${fmt(c.start_s)}–${fmt(c.end_s)} s`;
        d.addEventListener("click", () => openClip(i));
        strip.appendChild(d);
      });
    }
    state.clips.forEach((c, i) => {
      const d = strip.children[i];
      d.classList.toggle("done", answered[i] >= c.n_questions);
      d.classList.toggle("partial", answered[i] > 0 && answered[i] < c.n_questions);
      d.classList.toggle("here", i === state.pos);
    });
  }

  function localDone(c, pending) {
    if (state.clip && c.clip_id === state.clip.clip_id) {
      return visibleQuestions().filter((q) => state.answers[q]).length;
    }
    const pend = pending[c.clip_id];
    return pend ? Math.max(c.answered, Object.keys(pend.answers).length) : c.answered;
  }

  // ------------------------------------------------------------------ per-frame update
  function rowAt(stream, t) {
    const rows = state.episode.streams[stream];
    for (let i = 0; i < rows.length; i++) if (rows[i].start_s <= t && t < rows[i].end_s) return i;
    return t >= state.clip.end_s && rows.length ? rows.length - 1 : -1;
  }

  function renderNow(t) {
    const now = $("now");
    if (!now.dataset.built) {
      now.textContent = "";
      for (const s of STREAMS) {
        const box = el("div", "now-row");
        box.dataset.stream = s.id;
        const top = el("div", "now-top");
        top.appendChild(el("span", "now-title", s.title));
        top.appendChild(el("span", "badge", ""));
        top.appendChild(el("span", "now-span", ""));
        box.appendChild(top);
        const desc = el("div", "now-desc", "");
        desc.addEventListener("click", () => desc.classList.toggle("open"));
        box.appendChild(desc);
        box.appendChild(el("div", "now-conf", ""));
        now.appendChild(box);
      }
      now.dataset.built = "1";
    }
    for (const s of STREAMS) {
      const i = rowAt(s.id, t);
      if (i === state.current[s.id]) continue;
      state.current[s.id] = i;
      const box = now.querySelector(`.now-row[data-stream="${s.id}"]`);
      const r = state.episode.streams[s.id][i];
      box.querySelector(".badge").textContent = r ? r.kind : "";
      box.querySelector(".badge").className = `badge kind-${r ? r.kind : "none"}`;
      box.querySelector(".now-span").textContent = r ? `${fmt(r.start_s)}–${fmt(r.end_s)} s` : "";
      const desc = box.querySelector(".now-desc");
      desc.textContent = r ? r.description : "—";
      desc.title = r ? r.description : "";
      const conf = box.querySelector(".now-conf");
      const known = r && r.confidence !== null && r.confidence !== undefined;
      conf.textContent = known ? confidenceText(r) : "";
      conf.classList.toggle("low", !!(r && isLow(r)));
      for (const seg of document.querySelectorAll(`#lane-${s.id} .seg`)) {
        seg.classList.toggle("current", Number(seg.dataset.row) === i);
      }
    }
  }

  function tick() {
    const p = state.player;
    if (p && state.clip) {
      let t = p.time;
      if (state.loop && !p.paused && t >= state.loop.end) { p.seek(state.loop.start); t = state.loop.start; }
      if (!p.paused && t >= state.clip.end_s) { p.pause(); p.seek(state.clip.end_s - p.frame / 2); t = p.time; }
      if (t < state.clip.start_s - 0.05) { p.seek(state.clip.start_s); t = state.clip.start_s; }
      const rate = playbackRate(t);
      if (p.rate !== rate) p.rate = rate;
      p.sync();
      $("playhead").style.left = `calc(var(--label-w) + (100% - var(--label-w) - var(--pad)) * ${Math.max(0, Math.min(1, frac(t)))})`;
      const fast = rate !== Number($("speed").value) ? `  ·  still: ${rate}×` : "";
      $("clock").textContent = `${fmt(t - state.clip.start_s)} / ${fmt(state.clip.end_s - state.clip.start_s)} s  ·  episode ${fmt(t)} s${fast}`;
      $("overlay-time").textContent = `${fmt(t)} s`;
      $("play-label").textContent = p.paused ? "Play" : "Pause";
      renderNow(t);
      if (window.phaselabelPossession) window.phaselabelPossession.update(state, t);
    }
    requestAnimationFrame(tick);
  }

  // still stretches of the clip: where every stream's row is idle, less a margin at each end that a motion
  // starts or stops in (none at the episode's own start and end); they play still_speed times faster
  function stillSpans() {
    const pb = state.study.playback;
    if (!pb || pb.still_speed <= 1) return [];
    const ep = state.episode, c = state.clip;
    const busy = STREAMS.flatMap((s) => (ep.streams[s.id] || []).filter((r) => r.kind !== "idle").map((r) => [r.start_s, r.end_s]))
      .sort((x, y) => x[0] - y[0]);
    const out = [];
    let from = 0;
    const gap = (a, b) => {
      const lo = a > 0 ? a + pb.still_margin_s : a, hi = b < ep.duration_s ? b - pb.still_margin_s : b;
      const x = Math.max(lo, c.start_s), y = Math.min(hi, c.end_s);
      if (hi - lo >= pb.still_min_s && y > x) out.push([x, y]);
    };
    for (const [a, b] of busy) {
      if (a > from) gap(from, a);
      from = Math.max(from, b);
    }
    if (ep.duration_s > from) gap(from, ep.duration_s);
    return out;
  }
  function playbackRate(t) {  // the chosen speed, times still_speed inside a still stretch (not while looping)
    const base = Number($("speed").value);
    const still = !state.loop && (state.still || []).some(([a, b]) => t >= a && t < b);
    return still ? base * state.study.playback.still_speed : base;
  }

  // ------------------------------------------------------------------ controls
  function seek(t) {
    const c = state.clip;
    const target = Math.max(c.start_s, Math.min(c.end_s - state.player.frame / 2, t));
    state.player.seek(target);
  }
  function togglePlay() {
    const p = state.player;
    if (p.paused) {
      if (p.time >= state.clip.end_s - p.frame) seek(state.loop ? state.loop.start : state.clip.start_s);
      p.play();
    } else p.pause();
  }
  function step(dt) { state.player.pause(); seek(state.player.time + dt); }
  const nudge = (dir, bySecond) => step(dir * (bySecond ? 1 : state.player.frame));  // a frame, or a second
  function jumpRow(dir) {
    const rows = rowsInClip(state.focusStream);
    const t = state.player.time;
    const starts = rows.map((r) => Math.max(r.start_s, state.clip.start_s));
    let target;
    if (dir > 0) target = starts.find((s) => s > t + 1e-3);
    else target = starts.filter((s) => s < t - 0.25).pop();
    if (target === undefined) target = dir > 0 ? null : state.clip.start_s;
    if (target !== null) {
      seek(target);
      select(state.focusStream, rowAt(state.focusStream, Math.max(target, state.clip.start_s)));
    }
  }
  function toggleLoop() {
    if (state.loop) { state.loop = null; renderLoop(); return; }
    const i = rowAt(state.focusStream, state.player.time);
    const r = state.episode.streams[state.focusStream][i];
    if (!r) return;
    state.loop = { start: Math.max(r.start_s, state.clip.start_s), end: Math.min(r.end_s, state.clip.end_s), stream: state.focusStream };
    renderLoop();
    seek(state.loop.start);
    state.player.play();
  }
  function renderLoop() {
    const band = $("loopband");
    $("btn-loop").classList.toggle("on", !!state.loop);
    if (!state.loop) { band.hidden = true; return; }
    band.hidden = false;
    const lw = "var(--label-w)", inner = "(100% - var(--label-w) - var(--pad))";
    band.style.left = `calc(${lw} + ${inner} * ${frac(state.loop.start)})`;
    band.style.width = `calc(${inner} * ${frac(state.loop.end) - frac(state.loop.start)})`;
  }

  function laneClick(ev) {
    if (ev.target.closest(".edge") || state.dragging) return;  // a boundary drag, not a click
    const seg = ev.target.closest(".seg");
    const lane = ev.target.closest(".lane");
    if (!lane) return;
    if (seg && seg.dataset.stream) setFocus(seg.dataset.stream);
    if (seg && seg.dataset.row !== undefined) select(seg.dataset.stream, Number(seg.dataset.row));
    if (seg && seg.dataset.rowStart !== undefined) {
      seek(Math.max(Number(seg.dataset.rowStart), state.clip.start_s));
      return;
    }
    const box = lane.getBoundingClientRect();
    seekFraction((ev.clientX - box.left) / box.width);
  }
  function axisSeek(ev) {
    const box = $("axis").getBoundingClientRect();
    seekFraction(Math.max(0, Math.min(1, (ev.clientX - box.left) / box.width)));
  }
  const seekFraction = (f) => seek(state.clip.start_s + f * (state.clip.end_s - state.clip.start_s));

  // corrections: every one a key (the help overlay lists them); Ctrl/Cmd+Z and Ctrl+Y as in editors
  function correctionKey(ev) {
    const k = ev.key, lower = k.toLowerCase(), mod = ev.ctrlKey || ev.metaKey;
    if (mod && lower === "z") { undoRedo(ev.shiftKey ? "redo" : "undo"); return true; }
    if (mod && lower === "y") { undoRedo("redo"); return true; }
    if (mod || ev.altKey) return false;
    if (k === "ArrowUp") focusStreamBy(-1);
    else if (k === "ArrowDown") focusStreamBy(1);
    else if (lower === "s") selectAtPlayhead();
    else if (lower === "b") moveEdge("start", playheadFrame());
    else if (lower === "e") moveEdge("end", playheadFrame());
    else if (k === ",") nudgeEdge("start", -1);
    else if (k === ".") nudgeEdge("start", 1);
    else if (k === "<") nudgeEdge("end", -1);
    else if (k === ">") nudgeEdge("end", 1);
    else if (lower === "k") openEditor("kind");
    else if (lower === "v") openEditor("verb");
    else if (lower === "o") openEditor("object");
    else if (lower === "x") act("split", { frame: playheadFrame() });
    else if (lower === "m") act("merge", {});
    else if (lower === "w") toggleFlag("wrong");
    else if (lower === "u") toggleFlag("unsure");
    else if (k === "z") undoRedo("undo");
    else if (k === "Z" || lower === "y") undoRedo("redo");
    else return false;
    return true;
  }

  function onKey(ev) {
    if (ev.target && ["INPUT", "SELECT", "TEXTAREA"].includes(ev.target.tagName)) return;
    if (!$("login").hidden || !$("profile").hidden || !$("editor").hidden) return;
    if (!$("help").hidden) { if (ev.key === "Escape" || ev.key === "?") $("help").hidden = true; return; }
    if (!state.clip) return;
    if (correctionKey(ev)) { ev.preventDefault(); return; }
    const k = ev.key;
    const choice = ev.ctrlKey || ev.metaKey ? undefined : CHOICES.find((c) => c.key === k.toLowerCase());
    let handled = true;
    if (k === " ") togglePlay();
    else if (k === "ArrowLeft") nudge(-1, ev.shiftKey);
    else if (k === "ArrowRight") nudge(1, ev.shiftKey);
    else if (k === "[") jumpRow(-1);
    else if (k === "]") jumpRow(1);
    else if (k === "l" || k === "L") toggleLoop();
    else if (k === "Escape") { state.loop = null; renderLoop(); }
    else if (["1", "2", "3", "4"].includes(k)) {
      const q = QUESTIONS[Number(k) - 1].id;
      if (visibleQuestions().includes(q)) setActive(q);
    } else if (choice) {
      if (state.activeQ) answer(state.activeQ, choice.id);
    } else if (k === "a" || k === "A") allFair();
    else if (k === "Enter") openClip(state.pos + (ev.shiftKey ? -1 : 1));
    else if (k === "?") $("help").hidden = false;
    else if (k === "-" || k === "_") stepSpeed(-1);
    else if (k === "=" || k === "+") stepSpeed(1);
    else handled = false;
    if (handled) ev.preventDefault();
  }

  function stepSpeed(dir) {  // the next slower / faster playback speed of the speed menu
    const sel = $("speed");
    const i = Math.max(0, Math.min(sel.options.length - 1, sel.selectedIndex + dir));
    sel.selectedIndex = i;
    state.player.rate = Number(sel.value);
    toast(`playback ${sel.options[i].textContent}`, "info");
  }

  // ------------------------------------------------------------------ corrections
  const STREAM_TITLE = Object.fromEntries(STREAMS.map((x) => [x.id, x.title]));
  const playheadFrame = () => Math.round(state.player.time * state.episode.fps);

  async function loadCorrections(ep, force) {
    applyCorrections(ep, await fetchCorrections(ep, force));
  }
  // the server's corrections of an episode (null: the page holds them already)
  async function fetchCorrections(ep, force) {
    if (!force && state.corr && state.corr.episode === ep.episode_index) return null;
    return force
      ? api("GET", correctionsPath(ep.episode_index))
      : take(prefetched.corrections, ep.episode_index, correctionsPath(ep.episode_index));
  }
  function applyCorrections(ep, server) {
    if (!server) return;
    if (!ep.original) ep.original = JSON.parse(JSON.stringify(ep.streams));
    const entries = server.entries.map((e) => ({
      client_id: e.client_id, stream: e.stream, row_index: e.row_index, action: e.action, payload: e.payload,
    }));
    const known = new Set(entries.map((e) => e.client_id));
    for (const item of loadCorrQueue()) {  // made here but not yet stored: they stay in effect
      if (item.episode_index !== ep.episode_index || known.has(item.body.client_id)) continue;
      const b = item.body;
      entries.push({ client_id: b.client_id, stream: b.stream, row_index: b.row, action: b.action, payload: b.payload });
    }
    state.corr = { episode: ep.episode_index, entries, result: null };
    recompute(false);
  }

  function recompute(render = true) {
    const ep = state.episode && state.episode.episode_index === state.corr.episode ? state.episode : state.episodes[state.corr.episode];
    const result = PC.replay(ep.original, state.corr.entries, ep.fps, state.reviewer.reviewer_id);
    state.corr.result = result;
    ep.streams = result.streams;
    if (state.selected) {
      const n = ep.streams[state.selected.stream].length;
      if (state.selected.row >= n) state.selected.row = n - 1;
    }
    if (render && state.clip) { renderTimeline(); renderLoop(); }
  }

  function select(stream, row) {
    if (row === undefined || row === null || row < 0) return;
    state.selected = { stream, row };
    setFocus(stream);
    for (const seg of document.querySelectorAll(".lane .seg.selected")) seg.classList.remove("selected");
    const seg = document.querySelector(`#lane-${stream} .seg[data-row="${row}"]`);
    if (seg) seg.classList.add("selected");
    renderSelection();
  }
  const selectAtPlayhead = () => select(state.focusStream, rowAt(state.focusStream, state.player.time));

  function focusStreamBy(dir) {
    const order = STREAMS.map((x) => x.id);
    const i = order.indexOf(state.focusStream);
    setFocus(order[(i + dir + order.length) % order.length]);
    selectAtPlayhead();
  }

  function renderSelection() {
    const box = $("selection");
    if (!box) return;
    box.textContent = "";
    const sel = state.selected;
    const r = sel && state.episode ? state.episode.streams[sel.stream][sel.row] : null;
    if (!r) {
      box.appendChild(el("span", "sel-hint", "No row selected: S selects the row under the playhead, ↑ ↓ change the stream, click a row."));
      return;
    }
    const changed = state.corr && state.corr.result && state.corr.result.changed[sel.stream].includes(sel.row);
    box.appendChild(el("span", "sel-what", `${STREAM_TITLE[sel.stream]} · row ${sel.row + 1}`));
    box.appendChild(el("span", `badge kind-${r.kind}`, r.kind));
    box.appendChild(el("span", "sel-labels", [r.verb, r.object].filter(Boolean).join(" · ") || "—"));
    box.appendChild(el("span", "sel-span", `${fmt(r.start_s)}–${fmt(r.end_s)} s · frames ${r.start_frame}–${r.end_frame}`));
    if (changed) box.appendChild(el("span", "sel-tag corrected-tag", "corrected"));
    if (r.review_flag) box.appendChild(el("span", `sel-tag flag-tag-${r.review_flag}`, `marked ${r.review_flag}`));
    if (r.confidence !== null && r.confidence !== undefined) box.appendChild(el("span", `sel-conf${isLow(r) ? " low" : ""}`, confidenceText(r)));
    const n = state.corr && state.corr.result ? state.corr.result.done.length : 0;
    box.appendChild(el("span", "sel-count", `${n} change(s) in this episode · Z undo · Shift+Z redo`));
  }

  // append one change made to the selected row: shown at once, stored (or queued) in the background
  function act(action, payload) {
    const sel = state.selected;
    if (!sel) { toast("Select a row first: S (the row under the playhead) or click a row", "error"); return false; }
    const ep = state.episode;
    const rows = ep.streams[sel.stream];
    const r = rows[sel.row];
    try { PC.applyEdit(rows, action, sel.row, payload, sel.stream, ep.fps); }
    catch (err) { toast(err.message, "error"); return false; }
    const e = { client_id: newClientId(), stream: sel.stream, row_index: sel.row, action, payload };
    state.corr.entries.push(e);
    recompute();
    if (action === "split") select(sel.stream, sel.row + 1);  // the part after the playhead
    queueCorrection(e, [r.start_frame, r.end_frame]);
    answerByCorrections();
    return true;
  }

  // a correction is a judgment, and answers for the reviewer the clip's questions not answered yet: an original
  // row of the clip whose frames now mostly carry another label (kind, verb or object), or that is marked wrong,
  // makes its stream's question Not fair; a boundary inside the clip that the original rows did not have, or an
  // original one that is gone, the time question. The same holds for rows corrected in an earlier clip of the
  // episode when the clip opens. An answer given stays as it is (an undo does not take it back: F does)
  function answersFromCorrections() {
    const res = state.corr && state.corr.result;
    const ep = state.episode;
    if (!res || !ep.original || state.corr.episode !== ep.episode_index || !state.clip) return {};
    const fps = ep.fps, out = {};
    const lo = Math.round(state.clip.start_s * fps), hi = Math.round(state.clip.end_s * fps);
    const label = (r) => JSON.stringify([r.kind, r.verb || "", r.object || null]);
    const inside = (f) => lo < f && f < hi;
    for (const stream of Object.keys(res.changed)) {
      if (!res.changed[stream].length && !res.flagged[stream].length) continue;
      const orig = ep.original[stream] || [], now = ep.streams[stream];
      for (const o of orig) {
        if (o.end_frame <= lo || o.start_frame >= hi) continue;
        let other = 0;
        for (const r of now) {
          const overlap = Math.min(o.end_frame, r.end_frame) - Math.max(o.start_frame, r.start_frame);
          if (overlap > 0 && (label(r) !== label(o) || r.review_flag === "wrong")) other += overlap;
        }
        if (2 * other > o.end_frame - o.start_frame) out[stream] = "not_fair";
      }
      const before = new Set(orig.flatMap((o) => [o.start_frame, o.end_frame]).filter(inside));
      const after = new Set(now.flatMap((r) => [r.start_frame, r.end_frame]).filter(inside));
      if (before.size !== after.size || [...after].some((f) => !before.has(f))) out.time = "not_fair";
    }
    const vis = visibleQuestions();
    for (const q of Object.keys(out)) if (!vis.includes(q) || state.answers[q]) delete out[q];
    return out;
  }
  function answerByCorrections() {
    const derived = answersFromCorrections();
    if (!Object.keys(derived).length) return;
    Object.assign(state.answers, derived);
    showAnswers();
    queueAnswers(state.clip.clip_id, derived);
    if (derived[state.activeQ]) markActive(visibleQuestions().find((x) => !state.answers[x]) || state.activeQ);
    renderProgress();
  }

  // every question of the clip not answered yet is Fair, then the next clip (one key for a clean clip)
  function allFair() {
    const open = visibleQuestions().filter((q) => !state.answers[q]);
    if (open.length) {
      const given = Object.fromEntries(open.map((q) => [q, "fair"]));
      Object.assign(state.answers, given);
      showAnswers();
      queueAnswers(state.clip.clip_id, given);
      renderProgress();
    }
    openClip(state.pos + 1);
  }

  function undoRedo(which) {
    const res = state.corr.result;
    const stack = which === "undo" ? res.doneEntries : res.undoneEntries;
    if (!stack.length) { toast(`nothing to ${which}`, "info"); return; }
    const top = stack[stack.length - 1];
    const e = { client_id: newClientId(), stream: top.stream, row_index: null, action: which, payload: { target: top.client_id } };
    state.corr.entries.push(e);
    state.selected = { stream: top.stream, row: Math.max(0, top.row_index) };
    recompute();
    select(top.stream, Math.min(top.row_index, state.episode.streams[top.stream].length - 1));
    queueCorrection(e, null);
    answerByCorrections();
    toast(`${which === "undo" ? "undone" : "redone"}: ${top.action.replace("_", " ")} on ${STREAM_TITLE[top.stream]}`, "info");
  }

  function moveEdge(edge, frame) {
    return act(edge === "start" ? "move_start" : "move_end", { frame });
  }
  function nudgeEdge(edge, dir) {
    const sel = state.selected;
    if (!sel) { act("move_start", {}); return; }
    const r = state.episode.streams[sel.stream][sel.row];
    moveEdge(edge, (edge === "start" ? r.start_frame : r.end_frame) + dir);
  }
  function toggleFlag(flag) {
    const sel = state.selected;
    const r = sel ? state.episode.streams[sel.stream][sel.row] : null;
    act("mark", { flag: r && r.review_flag === flag ? null : flag });
  }

  // the label editor: kind / verb / object with completion (the lexicon, the episode's objects)
  function openEditor(field) {
    const sel = state.selected;
    if (!sel) { toast("Select a row first: S (the row under the playhead) or click a row", "error"); return; }
    const ep = state.episode;
    const r = ep.streams[sel.stream][sel.row];
    const fill = (id, values) => {
      const list = $(id);
      list.textContent = "";
      for (const v of values) {
        const o = el("option");
        o.value = typeof v === "string" ? v : v.name;
        if (typeof v !== "string" && v.synonyms && v.synonyms.length) o.label = v.synonyms.join(", ");
        list.appendChild(o);
      }
    };
    fill("list-kinds", state.study.kinds[sel.stream]);
    // the episode's own verbs of this stream first, then (arms) the lexicon's phrases
    const own = [...new Set((ep.original || ep.streams)[sel.stream].map((x) => x.verb).filter(Boolean))];
    const verbs = [...own, ...(sel.stream === "base" ? [] : state.study.verbs.filter((v) => !own.includes(v)))];
    fill("list-verbs", verbs);
    fill("list-objects", state.episode.objects || []);
    completions.kind = state.study.kinds[sel.stream].slice();
    completions.verb = verbs;
    completions.object = [...(state.episode.objects || []).map((o) => o.name),
      ...(state.episode.objects || []).flatMap((o) => o.synonyms || [])];
    $("editor-title").textContent = `${STREAM_TITLE[sel.stream]} · row ${sel.row + 1} · ${fmt(r.start_s)}–${fmt(r.end_s)} s`;
    $("edit-kind").value = r.kind;
    $("edit-verb").value = r.verb || "";
    editorVerb.typed = false;
    editorVerb.kind = r.kind;
    $("edit-object").value = r.object || "";
    $("editor-error").textContent = "";
    if (state.player) state.player.pause();
    $("editor").hidden = false;
    const input = $(`edit-${field}`);
    input.focus();
    input.select();
  }
  function closeEditor() {
    // give the focus back at once (a hidden input keeps it until the next frame: the next key would go to it)
    if (document.activeElement && $("editor").contains(document.activeElement)) document.activeElement.blur();
    $("editor").hidden = true;
  }

  // inline completion in the editor: typing a word's start fills in the first candidate with the rest
  // selected (keep typing to overwrite it, Delete to drop it, Enter or Tab to take it), as a spreadsheet does;
  // text that is a whole candidate already is left alone
  const completions = { kind: [], verb: [], object: [] };
  function inlineComplete(field) {
    const input = $(`edit-${field}`);
    input.addEventListener("input", (ev) => {
      if (!ev.inputType || !ev.inputType.startsWith("insert")) return;  // deleting never completes
      const typed = input.value;
      if (!typed || input.selectionStart !== typed.length) return;
      const low = typed.toLowerCase();
      // a whole candidate typed stays as typed ("reach" is not turned into "reach for")
      if (completions[field].some((c) => c.toLowerCase() === low)) return;
      const hit = completions[field].find((c) => c.toLowerCase().startsWith(low) && c.length > typed.length);
      if (!hit) return;
      input.value = typed + hit.slice(typed.length);
      input.setSelectionRange(typed.length, input.value.length);
    });
  }
  // a new kind brings its own word as the verb ("grasp" -> "release": the verb "grasp" would be stale), as long
  // as the reviewer has not typed a verb in this editor; the old verb comes back when the kind does
  const editorVerb = { typed: false, kind: null };
  function verbFollowsKind() {
    $("edit-verb").addEventListener("input", () => { editorVerb.typed = true; });
    $("edit-kind").addEventListener("input", () => {
      if (editorVerb.typed || !state.selected) return;
      const kind = $("edit-kind").value.trim();
      const sel = state.selected;
      if (!state.study.kinds[sel.stream].includes(kind)) return;
      const r = state.episode.streams[sel.stream][sel.row];
      $("edit-verb").value = kind === r.kind ? (r.verb || "") : kindVerb(kind);
    });
  }
  const kindVerb = (kind) => (kind === "tool-use" ? "use" : kind);

  function submitEditor(ev) {
    ev.preventDefault();
    const sel = state.selected;
    const r = state.episode.streams[sel.stream][sel.row];
    const kind = $("edit-kind").value.trim(), verb = $("edit-verb").value.trim(), obj = $("edit-object").value.trim();
    if (!state.study.kinds[sel.stream].includes(kind)) {
      $("editor-error").textContent = `kind must be one of ${state.study.kinds[sel.stream].join(", ")}`;
      return;
    }
    const payload = {};
    if (kind !== r.kind) payload.kind = kind;
    if (verb !== (r.verb || "")) payload.verb = verb;
    if ((obj || null) !== (r.object || null)) payload.object = obj || null;
    closeEditor();
    if (Object.keys(payload).length) act("set", payload);
  }

  // dragging a boundary handle with the mouse
  function addEdge(seg, stream, row, edge) {
    const h = el("div", `edge edge-${edge}`);
    h.dataset.edge = edge;
    h.title = `drag to move the ${edge} (or ${edge === "start" ? "B" : "E"}: at the playhead)`;
    h.addEventListener("pointerdown", (ev) => startDrag(ev, stream, row, edge));
    seg.appendChild(h);
  }
  function startDrag(ev, stream, row, edge) {
    ev.preventDefault();
    ev.stopPropagation();
    select(stream, row);
    const lane = $(`lane-${stream}`);
    const box = lane.getBoundingClientRect();
    const ghost = el("div", "drag-ghost");
    lane.appendChild(ghost);
    state.dragging = true;
    const timeAt = (x) => state.clip.start_s + Math.max(0, Math.min(1, (x - box.left) / box.width)) * (state.clip.end_s - state.clip.start_s);
    let t = null;
    const move = (e) => { t = timeAt(e.clientX); ghost.style.left = pct(t); };
    const up = (e) => {
      window.removeEventListener("pointermove", move);
      window.removeEventListener("pointerup", up);
      ghost.remove();
      setTimeout(() => { state.dragging = false; }, 0);
      if (t === null) return;  // a click on the handle, no drag
      t = timeAt(e.clientX);
      moveEdge(edge, Math.round(t * state.episode.fps));
    };
    window.addEventListener("pointermove", move);
    window.addEventListener("pointerup", up);
  }

  // ------------------------------------------------------------------ clips
  async function loadEpisode(index) {
    if (!state.episodes[index]) state.episodes[index] = await api("GET", `/api/episodes/${index}`);
    return state.episodes[index];
  }

  // the next clip's episode, stored answers and corrections are fetched while the reviewer works on this one,
  // so that opening it waits on no request; anything this page then changes drops the fetched copy (queueAnswers,
  // queueCorrection), and a failed prefetch is simply asked again
  const prefetched = { answers: {}, corrections: {} };
  const answersPath = (clipId) =>
    `/api/reviewers/${encodeURIComponent(state.reviewer.reviewer_id)}/answers/${encodeURIComponent(clipId)}`;
  const correctionsPath = (ep) => `/api/corrections/${encodeURIComponent(state.reviewer.reviewer_id)}/${ep}`;
  async function take(store, key, path) {
    const p = store[key];
    delete store[key];
    if (p) { try { return await p; } catch (_) { /* asked again below */ } }
    return api("GET", path);
  }
  // a clip handed to this reviewer while the page is open (two others disagreed on it) comes next: the reviewer's
  // clip list is asked again with each prefetch, and a disputed clip not answered yet that the page has elsewhere
  // moves to right after the one on screen
  async function takeHandedClips() {
    const rid = state.reviewer.reviewer_id;
    const handed = await api("GET", `/api/reviewers/${encodeURIComponent(rid)}/handed`);
    let moved = 0;
    for (const c of handed.clips) {
      if (!c.disputed || !c.disputed.length || c.answered) continue;
      const at = state.clips.findIndex((x) => x.clip_id === c.clip_id);
      if (at < 0 || at === state.pos) continue;
      const known = state.clips[at];
      const isNew = !known.disputed || known.disputed.join() !== c.disputed.join();
      known.disputed = c.disputed;
      if (!isNew || at === state.pos + 1) continue;
      state.clips.splice(at, 1);
      const here = state.clips.findIndex((x) => x.clip_id === state.clip.clip_id);
      state.pos = here;
      state.clips.splice(here + 1, 0, known);
      moved += 1;
    }
    if (moved) {
      $("clip-strip").textContent = "";  // drawn again in the new order
      renderProgress();
      toast(`${moved} clip(s) two reviewers disagreed on come next: your review decides`, "info");
    }
    return moved;
  }

  function prefetch(i) {
    if (state.reviewer && state.clip) {
      takeHandedClips().then((moved) => { if (moved) prefetch(state.pos + 1); }).catch(() => {});
    }
    const clip = state.clips[i];
    if (!clip || !state.reviewer) return;
    const quiet = (p) => { p.catch(() => {}); return p; };
    loadEpisode(clip.episode_index).catch(() => {});
    if (!prefetched.answers[clip.clip_id]) prefetched.answers[clip.clip_id] = quiet(api("GET", answersPath(clip.clip_id)));
    const ep = clip.episode_index;
    if ((!state.corr || state.corr.episode !== ep) && !prefetched.corrections[ep]) {
      prefetched.corrections[ep] = quiet(api("GET", correctionsPath(ep)));
    }
  }

  function setUpVideos(ep) {
    const head = $("video-head");
    const wristBox = $("wrists");
    wristBox.textContent = "";
    const cams = ep.cameras;
    const headCam = cams.find((c) => c.name === "head") || cams[0];
    const wrists = [];
    if (headCam) {
      if (head.dataset.src !== headCam.url) { head.src = headCam.url; head.dataset.src = headCam.url; }
      head.hidden = false;
      $("novideo").hidden = true;
    } else {
      head.removeAttribute("src");
      head.dataset.src = "";
      head.load();
      head.hidden = true;
      $("novideo").hidden = false;
    }
    for (const cam of cams.filter((c) => c !== headCam)) {
      const fig = el("figure", "wrist");
      const v = el("video");
      v.muted = true;
      v.playsInline = true;
      v.preload = "auto";
      v.src = cam.url;
      v.id = `video-${cam.name}`;
      fig.appendChild(v);
      fig.appendChild(el("figcaption", null, cam.name.replace("_", " ")));
      wristBox.appendChild(fig);
      wrists.push(v);
    }
    state.player = makePlayer(head, wrists, ep.fps);
    state.player.rate = Number($("speed").value);
  }

  let openSeq = 0;
  async function openClip(i) {
    if (i < 0 || i >= state.clips.length) {
      if (i >= state.clips.length) toast("That was the last clip. Thank you!", "info");
      return;
    }
    // everything the clip needs is fetched first; then the page switches to it in one go, so that a key pressed
    // meanwhile still acts on the clip on screen (and of two opens in flight the later one wins)
    const token = ++openSeq;
    if (state.player) state.player.pause();
    const clip = state.clips[i];
    const [ep, stored] = await Promise.all([
      loadEpisode(clip.episode_index),
      take(prefetched.answers, clip.clip_id, answersPath(clip.clip_id)),
    ]);
    const server = await fetchCorrections(ep, false);
    if (token !== openSeq) return;
    state.pos = i;
    const url = new URL(location.href);
    url.searchParams.set("clip", clip.clip_id);
    history.replaceState(null, "", url);
    const switching = !state.episode || state.episode.episode_index !== ep.episode_index;
    state.clip = clip;
    state.episode = ep;
    if (switching) state.selected = null;
    applyCorrections(ep, server);
    state.loop = null;
    state.answers = {};
    for (const [q, a] of Object.entries(stored.answers)) if (a !== "not_applicable") state.answers[q] = a;
    const pend = loadPending()[clip.clip_id];
    if (pend) Object.assign(state.answers, pend.answers);
    const derived = answersFromCorrections();
    Object.assign(state.answers, derived);
    if (switching || !state.player) setUpVideos(ep);
    $("now").dataset.built = "";
    $("clip-info").textContent = "";
    $("clip-info").appendChild(el("div", "task", ep.task || `episode ${ep.episode_index}`));
    $("clip-info").appendChild(el("div", "sub",
      `episode ${ep.episode_index} · ${fmt(clip.start_s)}–${fmt(clip.end_s)} s of ${fmt(ep.duration_s)} s`
      + (clip.confidence !== null && clip.confidence !== undefined ? ` · least row confidence ${clip.confidence.toFixed(2)}` : "")));
    if (clip.disputed && clip.disputed.length) {
      $("clip-info").appendChild(el("div", "disputed",
        `Two reviewers corrected ${clip.disputed.map((x) => STREAM_TITLE[x]).join(", ")} differently here: your review decides`));
    }
    renderTimeline();
    renderQuestions();
    renderLoop();
    renderProgress();
    seek(clip.start_s);
    if (Object.keys(derived).length) queueAnswers(clip.clip_id, derived);
    else if (clip.hidden.length && !Object.keys(stored.answers).length) queueAnswers(clip.clip_id, {});
    document.body.dataset.clip = clip.clip_id;
    setTimeout(() => prefetch(i + 1), 0);
  }

  // ------------------------------------------------------------------ reviewer set-up
  function askProfile() {
    return new Promise((resolve) => {
      const form = $("profile-form");
      const levels = {
        robotics_experience: state.study.experience_levels,
        annotation_experience: state.study.experience_levels,
        dataset_familiarity: state.study.familiarity,
      };
      for (const fs of form.querySelectorAll("fieldset")) {
        for (const old of fs.querySelectorAll("label")) old.remove();
        for (const v of levels[fs.dataset.field]) {
          const lab = el("label", "pill");
          const inp = el("input");
          inp.type = "radio";
          inp.name = fs.dataset.field;
          inp.value = v;
          inp.required = true;
          lab.appendChild(inp);
          lab.appendChild(el("span", null, PROFILE_LABELS[v] || v));
          fs.appendChild(lab);
        }
      }
      $("profile").hidden = false;
      form.onsubmit = async (ev) => {
        ev.preventDefault();
        const data = Object.fromEntries(new FormData(form).entries());
        try {
          state.reviewer = await api("PUT", `/api/reviewers/${encodeURIComponent(state.reviewer.reviewer_id)}/profile`, data);
          $("profile").hidden = true;
          resolve();
        } catch (err) { $("profile-error").textContent = err.message; }
      };
    });
  }

  function askLogin() {
    return new Promise((resolve) => {
      $("login").hidden = false;
      $("login-id").value = localStorage.getItem("phaselabel.review.last") || "";
      $("login-id").focus();
      $("login-form").onsubmit = async (ev) => {
        ev.preventDefault();
        try {
          const r = await api("POST", "/api/reviewers", { reviewer_id: $("login-id").value.trim(), name: $("login-name").value.trim() });
          $("login").hidden = true;
          resolve(r);
        } catch (err) { $("login-error").textContent = err.message; }
      };
    });
  }

  async function start() {
    const params = new URLSearchParams(location.search);
    if (params.has("token")) {  // the server set a cookie; keep the token out of the address bar
      const url = new URL(location.href);
      url.searchParams.delete("token");
      history.replaceState(null, "", url);
    }
    state.study = await api("GET", "/api/study");
    let rid = params.get("reviewer");
    let rec = null;
    if (rid) {
      try { rec = await api("POST", "/api/reviewers", { reviewer_id: rid }); } catch (err) { toast(err.message, "error"); }
    }
    if (!rec) rec = await askLogin();
    rid = rec.reviewer_id;
    localStorage.setItem("phaselabel.review.last", rid);
    const url = new URL(location.href);
    url.searchParams.set("reviewer", rid);
    history.replaceState(null, "", url);
    state.reviewer = rec;
    if (!rec.profile) await askProfile();
    const full = await api("GET", `/api/reviewers/${encodeURIComponent(rid)}`);
    state.reviewer = full;
    state.clips = full.clips;
    $("who").textContent = full.name ? `${full.name} (${rid})` : rid;
    $("app").hidden = false;
    showSaveState(false);
    flush();
    const want = params.get("clip");
    let i = state.clips.findIndex((c) => c.clip_id === want);
    if (i < 0) {
      const pending = loadPending();
      i = Math.max(0, state.clips.findIndex((c) => localDone(c, pending) < c.n_questions));
    }
    await openClip(i);
    document.body.dataset.ready = "1";
  }

  function renderLegend() {
    const box = $("legend");
    box.textContent = "";
    const kinds = ["approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "idle", "navigate", "turn"];
    const items = [
      ...kinds.map((k) => [`kind-${k}`, k]),
      ["event-close", "gripper closes (dashed: opens)"],
      ["seg-swatch corrected", "corrected"], ["seg-swatch low-conf", "low confidence (?)"],
      ["seg-swatch flag-wrong", "marked wrong"], ["seg-swatch flag-unsure", "marked unsure"],
      ["still-swatch", "still: every stream idle, played faster"],
    ];
    for (const [cls, text] of items) {
      const item = el("span", "legend-item");
      item.appendChild(el("span", `swatch ${cls}`));
      item.appendChild(document.createTextNode(text));
      box.appendChild(item);
    }
    box.appendChild(el("span", "legend-hint", "press ? for keyboard shortcuts"));
  }

  // ------------------------------------------------------------------ wiring
  renderLegend();
  $("btn-play").addEventListener("click", togglePlay);
  $("btn-back").addEventListener("click", (e) => nudge(-1, e.shiftKey));
  $("btn-fwd").addEventListener("click", (e) => nudge(1, e.shiftKey));
  $("btn-prev-row").addEventListener("click", () => jumpRow(-1));
  $("btn-next-row").addEventListener("click", () => jumpRow(1));
  $("btn-loop").addEventListener("click", toggleLoop);
  $("btn-prev-clip").addEventListener("click", () => openClip(state.pos - 1));
  $("btn-next-clip").addEventListener("click", () => openClip(state.pos + 1));
  $("btn-all-fair").addEventListener("click", () => { if (state.clip) allFair(); });
  $("speed").addEventListener("change", () => { state.player.rate = Number($("speed").value); $("speed").blur(); });
  $("tracks").addEventListener("click", laneClick);
  $("axis").addEventListener("mousedown", (ev) => {
    axisSeek(ev);
    const move = (e) => axisSeek(e);
    const up = () => { window.removeEventListener("mousemove", move); window.removeEventListener("mouseup", up); };
    window.addEventListener("mousemove", move);
    window.addEventListener("mouseup", up);
  });
  $("video-head").addEventListener("click", togglePlay);
  $("help-button").addEventListener("click", () => { $("help").hidden = false; });
  $("help-close").addEventListener("click", () => { $("help").hidden = true; });
  $("editor-form").addEventListener("submit", submitEditor);
  $("editor-form").addEventListener("keydown", (ev) => { if (ev.key === "Escape") { ev.preventDefault(); closeEditor(); } });
  $("editor-cancel").addEventListener("click", closeEditor);
  for (const field of ["kind", "verb", "object"]) inlineComplete(field);
  verbFollowsKind();
  document.addEventListener("keydown", onKey);
  // a clicked button gives the focus back, so that Space and Enter stay shortcuts and never re-click it
  document.addEventListener("click", (e) => {
    const b = e.target.closest && e.target.closest("button");
    if (b && !b.closest("form")) setTimeout(() => b.blur(), 0);
  }, true);
  requestAnimationFrame(tick);
  // and now and then while the page is open (not only when a clip opens)
  setInterval(() => { if (state.clip && !document.hidden) takeHandedClips().catch(() => {}); }, HANDED_CHECK_MS);
  start().catch((err) => toast(`could not start: ${err.message}`, "error"));
})();
