// phaselabel review page: the corrections replay, the same rules as phaselabel/review/corrections.py
// (the page shows a change at once, before the server has it; tests compare both replays row for row).
"use strict";

(() => {
  const ARM_KINDS = ["approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "idle"];
  const BASE_KINDS = ["navigate", "turn", "idle"];
  const FLAGS = ["wrong", "unsure"];
  const LABEL_FIELDS = ["kind", "verb", "object"];
  const MAX_TEXT = 200;

  const kindsOf = (stream) => (stream === "base" ? BASE_KINDS : ARM_KINDS);
  const t = (frame, fps) => Math.round((frame / fps) * 1e6) / 1e6;
  const clone = (x) => JSON.parse(JSON.stringify(x));

  class CorrectionError extends Error {}

  function frameOf(payload) {
    const f = payload.frame;
    if (!Number.isInteger(f)) throw new CorrectionError(`payload.frame must be a frame number (an integer), got ${f}`);
    return f;
  }
  function events(rows, start, end) {
    const pool = rows.flatMap((r) => r.gripper_events || []).sort((a, b) => a.frame - b.frame);
    return pool.filter((e) => start <= e.frame && e.frame < end).map(clone);
  }
  function union(...lists) {
    const out = [];
    for (const items of lists) for (const x of items || []) if (!out.some((y) => JSON.stringify(y) === JSON.stringify(x))) out.push(x);
    return out;
  }

  // one change applied to one stream's rows; throws CorrectionError when it does not apply
  function applyEdit(rows, action, index, payload, stream, fps) {
    const out = rows.map(clone);
    if (!Number.isInteger(index) || index < 0 || index >= out.length) {
      throw new CorrectionError(`${stream} has no row ${index} (it has ${out.length})`);
    }
    const row = out[index];
    const where = `${stream} row ${index} [${row.start_frame}, ${row.end_frame})`;
    if (action === "move_start") {
      const f = frameOf(payload);
      if (index === 0) throw new CorrectionError(`${where} is the first row: the episode starts there, its start cannot move`);
      const prev = out[index - 1];
      if (!(prev.start_frame < f && f < row.end_frame)) {
        throw new CorrectionError(`${where}: a start at frame ${f} must lie after the previous row's start (${prev.start_frame}) and before the row's end (${row.end_frame})`);
      }
      if (f === row.start_frame) throw new CorrectionError(`${where} already starts at frame ${f}`);
      const before = events([prev, row], prev.start_frame, f), after = events([prev, row], f, row.end_frame);
      Object.assign(prev, { end_frame: f, end_s: t(f, fps), gripper_events: before });
      Object.assign(row, { start_frame: f, start_s: t(f, fps), gripper_events: after });
    } else if (action === "move_end") {
      const f = frameOf(payload);
      if (index === out.length - 1) throw new CorrectionError(`${where} is the last row: the episode ends there, its end cannot move`);
      const next = out[index + 1];
      if (!(row.start_frame < f && f < next.end_frame)) {
        throw new CorrectionError(`${where}: an end at frame ${f} must lie after the row's start (${row.start_frame}) and before the next row's end (${next.end_frame})`);
      }
      if (f === row.end_frame) throw new CorrectionError(`${where} already ends at frame ${f}`);
      const before = events([row, next], row.start_frame, f), after = events([row, next], f, next.end_frame);
      Object.assign(row, { end_frame: f, end_s: t(f, fps), gripper_events: before });
      Object.assign(next, { start_frame: f, start_s: t(f, fps), gripper_events: after });
    } else if (action === "set") {
      const keys = Object.keys(payload);
      if (!keys.length || keys.some((k) => !LABEL_FIELDS.includes(k))) {
        throw new CorrectionError(`set changes ${LABEL_FIELDS.join(", ")}; got ${keys.join(", ")}`);
      }
      const changed = {};
      if ("kind" in payload) {
        if (!kindsOf(stream).includes(payload.kind)) {
          throw new CorrectionError(`${where}: kind '${payload.kind}' is not one of ${kindsOf(stream).join(", ")}`);
        }
        changed.kind = payload.kind;
      }
      if ("verb" in payload) {
        if (typeof payload.verb !== "string" || payload.verb.trim().length > MAX_TEXT) {
          throw new CorrectionError(`${where}: verb must be a text of at most ${MAX_TEXT} characters`);
        }
        changed.verb = payload.verb.trim();
      }
      if ("object" in payload) {
        const o = payload.object;
        if (o !== null && (typeof o !== "string" || o.trim().length > MAX_TEXT)) {
          throw new CorrectionError(`${where}: object must be a text of at most ${MAX_TEXT} characters or null`);
        }
        changed.object = typeof o === "string" ? (o.trim() || null) : null;
      }
      if (Object.entries(changed).every(([k, v]) => row[k] === v)) throw new CorrectionError(`${where} already has these labels`);
      Object.assign(row, changed);
      if ("verb" in changed) row.verbs = changed.verb ? [changed.verb] : [];
    } else if (action === "split") {
      const f = frameOf(payload);
      if (!(row.start_frame < f && f < row.end_frame)) throw new CorrectionError(`${where}: a split at frame ${f} must lie strictly inside the row`);
      const second = clone(row);
      const before = events([row], row.start_frame, f), after = events([row], f, row.end_frame);
      Object.assign(row, { end_frame: f, end_s: t(f, fps), gripper_events: before });
      Object.assign(second, { start_frame: f, start_s: t(f, fps), gripper_events: after });
      out.splice(index + 1, 0, second);
    } else if (action === "merge") {
      if (index === out.length - 1) throw new CorrectionError(`${where} is the last row: there is no next row to merge it with`);
      const next = out.splice(index + 1, 1)[0];
      const phases = [...new Set([...(row.phase_ids || []), ...(next.phase_ids || [])])].sort((a, b) => a - b);
      Object.assign(row, {
        end_frame: next.end_frame, end_s: next.end_s,
        verbs: union(row.verbs, next.verbs), phase_ids: phases,
        gripper_events: events([row, next], row.start_frame, next.end_frame),
        provenance: union(row.provenance, next.provenance),
      });
    } else if (action === "mark") {
      const flag = payload.flag === undefined ? null : payload.flag;
      if (flag !== null && !FLAGS.includes(flag)) throw new CorrectionError(`${where}: flag must be one of wrong, unsure or null`);
      if ((row.review_flag === undefined ? null : row.review_flag) === flag) throw new CorrectionError(`${where} is already marked ${flag}`);
      if (flag === null) delete row.review_flag; else row.review_flag = flag;
    } else {
      throw new CorrectionError(`unknown action '${action}'`);
    }
    return out;
  }

  const key = (r) => JSON.stringify([r.start_frame, r.end_frame, r.kind, r.verb, r.object]);

  // a reviewer's corrected rows of one episode from the original rows and the log entries (in order)
  function replay(original, entries, fps, reviewer) {
    const done = [], undone = [], skipped = [];
    const states = [original];
    for (const e of entries) {
      if (e.action === "undo" || e.action === "redo") {
        const [stack, other] = e.action === "undo" ? [done, undone] : [undone, done];
        const target = e.payload && e.payload.target;
        if (!stack.length) { skipped.push([e.client_id, `nothing to ${e.action}`]); continue; }
        if (target !== undefined && target !== null && target !== stack[stack.length - 1].client_id) {
          skipped.push([e.client_id, `${e.action} names another change`]);
          continue;
        }
        const moved = stack.pop();
        other.push(moved);
        if (e.action === "undo") states.pop();
        else states.push(applied(states[states.length - 1], moved, fps));
        continue;
      }
      try { states.push(applied(states[states.length - 1], e, fps)); }
      catch (err) { if (err instanceof CorrectionError) { skipped.push([e.client_id, err.message]); continue; } throw err; }
      done.push(e);
      undone.length = 0;
    }
    const final = states[states.length - 1];
    const human = `human:${reviewer}`;
    const streams = {}, changed = {}, flagged = {};
    for (const [name, rows] of Object.entries(final)) {
      const known = new Set((original[name] || []).map(key));
      streams[name] = rows.map(clone);
      changed[name] = [];
      flagged[name] = [];
      streams[name].forEach((r, k) => {
        if (!known.has(key(r))) {
          changed[name].push(k);
          r.provenance = [...(r.provenance || []).filter((p) => p !== human), human];
        }
        if (FLAGS.includes(r.review_flag)) flagged[name].push(k);
      });
    }
    return { streams, changed, flagged, done: done.map((e) => e.client_id), undone: undone.map((e) => e.client_id),
      doneEntries: done.slice(), undoneEntries: undone.slice(), skipped };
  }

  function applied(state, e, fps) {
    const next = { ...state };
    next[e.stream] = applyEdit(state[e.stream], e.action, e.row_index, e.payload || {}, e.stream, fps);
    return next;
  }

  window.PhaselabelCorrections = { applyEdit, replay, kindsOf, CorrectionError, FLAGS, LABEL_FIELDS };
})();
