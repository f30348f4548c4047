// encircle dashboard: one WebSocket to /ws (docs/protocol.md), drawing once per animation frame.
'use strict';
(() => {
  const MAIN_GAINS = {  // slider range and step; the proven range comes from the server's hello
    beta: [-1.99, -0.01, 0.01], rho: [0.005, 0.5, 0.005], b: [0.1, 3, 0.05],
    forgetting: [0.01, 1, 0.01], information: [0.01, 1, 0.01], alpha: [0, 0.99, 0.001],
  };
  const MAIN_CHOICES = ['estimator', 'controller'];  // shown above the sliders, not under "More parameters"
  const HISTORY_FIELDS = ['t', 'flags', 'as_error_norm', 'agent_error_norms', 'radius', 'radius_requirement', 'clearance',
                          'center_error_norm', 'estimate_difference'];
  const TRAIL_POINTS = 600;  // positions kept per trail
  const PLOT_HEIGHT = 150;
  // The palette is the page's CSS variables (light or dark), read again when the theme changes.
  const COLORS = {};
  function readColors() {
    const css = getComputedStyle(document.documentElement);
    for (const [key, name] of [['a1', '--a1'], ['a2', '--a2'], ['tg', '--tg'], ['ce', '--ce'], ['ct', '--ct'], ['grid', '--grid'],
      ['axis', '--axis'], ['ink', '--ink'], ['line', '--line'], ['panel', '--panel']]) COLORS[key] = css.getPropertyValue(name).trim();
  }
  // Theme: "auto" follows the system (prefers-color-scheme), or the person's choice, kept in local storage.
  const THEMES = ['auto', 'light', 'dark'];
  function applyTheme(theme) {
    if (theme === 'auto') delete document.documentElement.dataset.theme; else document.documentElement.dataset.theme = theme;
    try { localStorage.setItem('encircle.theme', theme); } catch (e) { /* storage may be off */ }
    readColors();
  }
  let theme = 'auto';
  try { theme = localStorage.getItem('encircle.theme') || 'auto'; } catch (e) { /* storage may be off */ }
  if (!THEMES.includes(theme)) theme = 'auto';
  applyTheme(theme);

  const $ = (id) => document.getElementById(id);

  /// Fixed-capacity ring of numbers: no reallocation per state.
  class Ring {
    constructor(n) { this.a = new Float64Array(n); this.n = n; this.len = 0; this.head = 0; }
    push(v) { this.a[this.head] = v; this.head = (this.head + 1) % this.n; if (this.len < this.n) this.len++; }
    at(i) { return this.a[(this.head - this.len + i + this.n) % this.n]; }
    toArray() { const out = new Array(this.len); for (let i = 0; i < this.len; i++) out[i] = this.at(i); return out; }
    clear() { this.len = 0; this.head = 0; }
  }

  // The plotted series: every step of the run, from the server's history and then each state's "steps". Gaps
  // (no value) are null, which uPlot draws as a break; NaN would break its y range and leave the plot blank.
  const series = {};
  const SERIES = ['k', 't', 'e', 'e1', 'e2', 'r', 'req', 'clr', 'es', 'diff', 'flags'];
  for (const name of SERIES) series[name] = [];
  let historyId = null;      // the history request under way for this run, if any
  let historyRows = null;    // its parts so far
  let bufferedSteps = [];    // "steps" that came while it was under way
  let dataVersion = 0, plottedVersion = -1, plottedK = null;
  // The states this page received (about 30 a second), so that a click on a live run's plot can show that moment
  // in the views without stopping the run; the newest SEEN_STATES only.
  const SEEN_STATES = 3000;
  const seen = new Map();
  let inspectState = null;  // the received state shown instead of the newest, while inspecting a live run  // what the plots show, to redraw only on change
  const trails = {};
  for (const name of ['a1x', 'a1y', 'a1z', 'a2x', 'a2y', 'a2z', 'cx', 'cy', 'cz']) trails[name] = new Ring(TRAIL_POINTS);

  let retryTimer = null;
  let ws = null, retries = 0, nextId = 1, dirty = true, gainsDirty = true;
  let hello = null, latest = null, runId = null, lastK = null, canControl = false;
  let gains = {}, ranges = {}, outside = [];
  const pending = new Map();

  // ---- messages to the person ----
  function showMessage(text, kind = 'error', ms = 6000) {
    const box = document.createElement('div');
    box.className = 'msg ' + (kind === 'info' ? 'info' : '');
    box.textContent = text;
    $('messages').appendChild(box);
    while ($('messages').children.length > 5) $('messages').firstChild.remove();
    setTimeout(() => box.remove(), ms);
  }

  function setConnection(kind, text) {
    const el = $('connection');
    el.className = 'conn ' + kind;
    el.textContent = text;
    // Disconnected: nothing can be commanded and nothing shown is current; the page says so.
    const offline = kind !== 'connected';
    document.body.classList.toggle('offline', offline);
    $('retry').hidden = kind !== 'disconnected';
    if (offline) {
      canControl = false;  // until the next hello says again
      gainsDirty = true;
      for (const c of document.querySelectorAll('.controls button, .controls select, #source, #loop, #scrub, .gain input, .gain select'))
        c.disabled = true;
      $('status').textContent = kind === 'disconnected' ? 'not connected: what is shown is the last state received' : 'connecting…';
    }
  }

  // ---- connection ----
  function connect() {
    const token = new URLSearchParams(location.search).get('token');
    const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws` +
                (token ? `?token=${encodeURIComponent(token)}` : '');
    setConnection('connecting', 'connecting…');
    ws = new WebSocket(url);
    ws.onopen = () => { retries = 0; setConnection('connected', 'connected'); };
    ws.binaryType = 'arraybuffer';
    const sock = ws;
    let inflating = null;  // the last compressed message still being inflated: later messages wait their turn
    ws.onmessage = (ev) => {
      if (typeof ev.data === 'string' && !inflating) return onText(ev.data);
      const text = typeof ev.data === 'string' ? Promise.resolve(ev.data) : inflate(ev.data);
      const turn = (inflating || Promise.resolve()).then(() => text).then(
        (t) => { if (sock === ws) onText(t); },
        () => showMessage('The server sent a compressed message that does not inflate'));
      inflating = turn;
      turn.then(() => { if (inflating === turn) inflating = null; });
    };
    ws.onclose = (ev) => {
      const delay = Math.min(10000, 500 * 2 ** retries++);
      setConnection('disconnected', `disconnected, retrying in ${Math.round(delay / 1000)} s`);
      if (ev.reason) showMessage('Connection closed by the server: ' + ev.reason);
      retryTimer = setTimeout(connect, delay);
    };
  }

  function onText(text) {
    let m;
    try { m = JSON.parse(text); } catch (e) { return showMessage('The server sent something that is not JSON'); }
    onMessage(m);
  }

  // History parts may come as binary messages of raw DEFLATE (docs/protocol.md, "Compressed answers"): about a
  // third of the bytes. Browsers without DecompressionStream("deflate-raw") ask for text.
  const canInflate = (() => { try { new DecompressionStream('deflate-raw'); return true; } catch (e) { return false; } })();
  function inflate(buffer) {
    return new Response(new Blob([buffer]).stream().pipeThrough(new DecompressionStream('deflate-raw'))).text();
  }

  function send(command) {
    if (!ws || ws.readyState !== WebSocket.OPEN) { showMessage('Not connected to the server'); return null; }
    command.id = nextId++;
    pending.set(command.id, command);
    ws.send(JSON.stringify(command));
    return command.id;
  }

  function onMessage(m) {
    switch (m.type) {
      case 'hello': onHello(m); break;
      case 'state': onState(m); break;
      case 'ack': {
        const c = pending.get(m.id); pending.delete(m.id);
        if (c && c.type === 'list') { buildSources(m.sources); if (hello) $('source').value = sourceValue(hello.source); }
        if (c && c.type === 'set_gains' && m.problems)
          for (const p of m.problems) if (p.severity === 'outside_proof') showMessage(p.message, 'info');
        break;
      }
      case 'error': {
        const c = pending.get(m.id); pending.delete(m.id);
        if (c && c.type === 'history') {
          if (m.id === historyId) { historyId = null; for (const st of bufferedSteps) appendRows(st.k, st); bufferedSteps = []; }
          break;  // replaced by a newer request, or the run changed: that run's hello asks again
        }
        showMessage((c ? `${c.type}${c.action ? ' ' + c.action : ''}: ` : '') + m.reason);
        if (c && c.type === 'set_gains') renderGains();  // put the sliders back to the gains in force
        break;
      }
      case 'event': onEvent(m); break;
      case 'history': onHistory(m); break;
    }
  }

  function onHello(m) {
    // After a reconnect, say what changed while the page was away: a new run, other gains (a restarted server).
    if (hello) {
      const changed = Object.keys(m.gains).filter((n) => gains[n] !== m.gains[n]);
      if (changed.length)
        showMessage(`Reconnected: the gains in force changed while disconnected (${changed.slice(0, 4).map((n) => `${n} ${fmt(gains[n])} → ${fmt(m.gains[n])}`).join(', ')}` +
                    `${changed.length > 4 ? ', …' : ''}); the server may have restarted with the scenario's gains`, 'info', 10000);
      else if (m.run !== runId) showMessage(`Reconnected to another run (run ${m.run}, ${m.source.name})`, 'info');
    }
    hello = m;
    canControl = m.can_control;
    $('gain-role').textContent = canControl ? '' : '(watching only: this server needs a control token)';
    ranges = {};
    for (const r of m.gain_catalogue.proven_ranges) ranges[r.field] = r;
    gains = m.gains;
    outside = m.gains_outside_proof || [];
    buildSources(m.sources);
    $('source').value = sourceValue(m.source);
    if (m.record_format) $('record-format').value = m.record_format;
    updateLogLink(m.source);
    for (const el of document.querySelectorAll('.controls button, .controls select, #source, #loop, #scrub')) el.disabled = !canControl;
    gainsDirty = true;
    buildGains(m.gain_catalogue.fields);
    // A new run, or the same run after a reconnect: either way the plots are fetched whole.
    clearRun(m.run);
  }

  // A source is one option of the picker: "scenario:NAME", "rig:NAME", "log:replay:NAME" or "log:recorded_input:NAME".
  function sourceValue(src) { return src.kind === 'log' ? `log:${src.mode}:${src.name}` : `${src.kind}:${src.name}`; }
  function sourceCommand(value) {
    const [kind, a, b] = value.split(':');
    return kind === 'log' ? { kind, mode: a, name: value.slice(kind.length + a.length + 2) } : { kind, name: a };
  }
  function buildSources(sources) {
    const select = $('source');
    select.innerHTML = '';
    const groups = [['Scenarios (simulated)', (s) => s.kind === 'scenario', (s) => [[`scenario:${s.name}`, s.error ? `${s.name} (unreadable)` : `${s.name} (M = ${s.targets})`]]],
                    ['Rigs (pose streams, cameras)', (s) => s.kind === 'rig', (s) => [[`rig:${s.name}`, s.error ? `${s.name} (unreadable)`
                      : s.may_start === false ? `${s.name} (${s.network.join(', ')}: the operator starts it)`
                      : `${s.name} (${s.type === 'camera' ? 'cameras' : 'poses'}, M = ${s.targets})`]]],
                    ['Logs: replay', (s) => s.kind === 'log', (s) => [[`log:replay:${s.name}`, s.name]]],
                    ['Logs: recorded range input (recomputed with your gains; starts paused)', (s) => s.kind === 'log', (s) => [[`log:recorded_input:${s.name}`, s.name]]]];
    for (const [label, keep, options] of groups) {
      const list = sources.filter(keep);
      if (!list.length) continue;
      const g = document.createElement('optgroup');
      g.label = label;
      for (const s of list)
        for (const [value, text] of options(s)) {
          const o = Object.assign(document.createElement('option'), { value, textContent: text });
          o.title = s.error || s.refusal || s.description || (s.bytes ? `${(s.bytes / 1e6).toFixed(1)} MB` : '');
          o.disabled = !!s.error || s.may_start === false;
          g.appendChild(o);
        }
      select.appendChild(g);
    }
  }

  function onEvent(m) {
    if (m.event === 'sources') {
      // A new recording or upload, or a file put in a folder: listed at once, the picker keeping its choice.
      buildSources(m.sources);
      if (hello) { hello.sources = m.sources; $('source').value = sourceValue(hello.source); }
      return;
    }
    if (m.event === 'gains') { gains = m.gains; outside = (m.problems || []).map((p) => p.field); renderGains(); }
    else if (m.event === 'finished') showMessage(`The run finished at step ${m.k}; Reset or pick a source to run again.`, 'info');
    else if (m.event === 'recording' && m.state === 'failed') showMessage('Not recording: ' + m.reason);
    else if (m.event === 'recording' && m.state === 'stopped' && m.reason) showMessage(`Recording ${m.file} stopped: ${m.reason}`);
    else if (m.event === 'recording' && m.state === 'stopped') showMessage(`Recording stopped: ${m.file} (${m.lines} lines)`, 'info', 4000);
    else if (m.event === 'error') showMessage(m.message);
    else if (m.event === 'source') {
      if (hello) hello.source = m.source;
      $('source').value = sourceValue(m.source);
      updateLogLink(m.source);
      showMessage(`Source: ${m.source.name}${m.source.mode ? ' (' + m.source.mode.replace('_', ' ') + ')' : ''}`, 'info', 2500);
      if (m.source.warning) showMessage(m.source.warning);
    }
    else if (m.event === 'recording' && m.state === 'started') showMessage(`Recording to ${m.file}`, 'info', 3000);
    else if (m.event === 'warning') showMessage(m.message);
  }

  function clearRun(id) {
    runId = id;
    lastK = null;
    for (const name of SERIES) series[name] = [];
    dataVersion++;
    seen.clear();
    inspectAt = null;
    inspectState = null;
    for (const t of Object.values(trails)) t.clear();
    view.auto = true;
    view.box = null;
    dirty = true;
    requestHistory();
  }

  // The whole run so far (a replay: the whole log), in parts; states' steps wait until it is in.
  function requestHistory() {
    historyRows = { k: [] };
    bufferedSteps = [];
    historyId = ws && ws.readyState === WebSocket.OPEN ? send({ type: 'history', from: 0, fields: HISTORY_FIELDS, compression: canInflate ? 'deflate' : 'none' }) : null;
  }

  const num = (v) => (v === null || v === undefined ? null : v);
  function appendRows(k, s) {
    // Rows in order of k, after what is plotted; a replay's states come back in time after a loop (cursor only).
    const last = series.k.length ? series.k[series.k.length - 1] : -Infinity;
    for (let i = 0; i < k.length; i++) {
      if (k[i] <= last) continue;
      series.k.push(k[i]);
      series.t.push(s.t[i]);
      series.flags.push(s.flags[i]);
      series.e.push(num(s.as_error_norm[i]));
      series.e1.push(num(s.agent_error_norms[0][i])); series.e2.push(num(s.agent_error_norms[1][i]));
      series.r.push(num(s.radius[i])); series.req.push(num(s.radius_requirement[i]));
      series.clr.push(num(s.clearance[i])); series.es.push(num(s.center_error_norm[i]));
      series.diff.push(num(s.estimate_difference[i]));
    }
    dataVersion++;
    dirty = true;
  }

  function onHistory(m) {
    if (m.id !== historyId || m.run !== runId) return;  // an answer for a run or request no longer shown
    const parts = historyRows;
    parts.k.push(...m.k);
    for (const [name, col] of Object.entries(m.series)) {
      if (name === 'agent_error_norms') {
        parts.agent_error_norms = parts.agent_error_norms || [[], []];
        parts.agent_error_norms[0].push(...col[0]); parts.agent_error_norms[1].push(...col[1]);
      } else {
        (parts[name] = parts[name] || []).push(...col);
      }
    }
    if (!m.done) return;
    pending.delete(m.id);
    historyId = null;
    for (const name of SERIES) series[name] = [];
    appendRows(parts.k, parts);
    for (const st of bufferedSteps) appendRows(st.k, st);
    bufferedSteps = [];
    historyRows = null;
  }

  function onSteps(st) {
    if (!st || !st.k.length) return;
    if (historyId !== null) {
      bufferedSteps.push(st);
      if (bufferedSteps.length > 600) requestHistory();  // the answer is slow to come: ask for the newer whole
      return;
    }
    const last = series.k.length ? series.k[series.k.length - 1] : null;
    const isReplay = latest && latest.replay && latest.replay.mode === 'replay';
    // A computed run sends every step; a first row beyond the next step means states were skipped (a slow page):
    // fetch the whole run again rather than plot a gap that did not happen.
    if (!isReplay && last !== null && st.k[0] > last + 1) return requestHistory();
    appendRows(st.k, st);
  }

  function onState(m) {
    if (m.run !== undefined && m.run !== runId) clearRun(m.run);
    latest = m;
    if (m.gains && gainsChanged(m)) { gains = m.gains; outside = m.gains_outside_proof || []; gainsDirty = true; }
    if (m.k === null) { dirty = true; return; }
    const isReplay = m.replay && m.replay.mode === 'replay';
    // A replay's plots hold the whole log and keep it through seeks and loops; its trails start again at a jump.
    if (lastK !== null && (m.k < lastK || (isReplay && m.k - lastK > 50))) {
      for (const t of Object.values(trails)) t.clear();
      view.auto = true;
    }
    if (!isReplay && lastK !== null && m.k < lastK) clearRun(m.run);  // a computed run went back: a new run
    onSteps(m.steps);
    if (m.k !== lastK) {
      lastK = m.k;
      seen.set(m.k, m);
      if (seen.size > SEEN_STATES) seen.delete(seen.keys().next().value);
      const a = m.agents_true || m.agents;
      trails.a1x.push(a[0][0]); trails.a1y.push(a[0][1]); trails.a1z.push(a[0][2]);
      trails.a2x.push(a[1][0]); trails.a2y.push(a[1][1]); trails.a2z.push(a[1][2]);
      trails.cx.push(m.center_estimate[0]); trails.cy.push(m.center_estimate[1]); trails.cz.push(m.center_estimate[2]);
    }
    dirty = true;
  }

  // ---- gains panel ----
  const gainInputs = {};
  function fmt(v) { return typeof v === 'number' ? String(+v.toPrecision(6)) : String(v); }

  function buildGains(fields) {
    const main = $('gains-main'), more = $('gains-more');
    main.innerHTML = ''; more.innerHTML = '';
    const choices = [];
    for (const f of fields) {
      const wrap = document.createElement('div');
      wrap.dataset.gain = f.name;
      wrap.title = f.help;
      let input, slider = null;
      if (MAIN_GAINS[f.name]) {
        const [lo, hi, step] = MAIN_GAINS[f.name];
        wrap.className = 'gain';
        wrap.innerHTML = `<label><span>${f.name}</span></label><div class="row"></div><div class="range"></div>`;
        slider = Object.assign(document.createElement('input'), { type: 'range', min: lo, max: hi, step });
        slider.setAttribute('aria-label', f.name + ' slider');
        input = Object.assign(document.createElement('input'), { type: 'number', step: 'any' });
        input.setAttribute('aria-label', f.name);
        wrap.querySelector('.row').append(slider, input);
        let timer = null;
        // A range input snaps to min + n step in floating point (-1.99 + 129 * 0.01 = -0.7000000000000002):
        // round to the step's decimals so that the gain sent is the number shown.
        const decimals = Math.max(0, -Math.floor(Math.log10(step)));
        slider.addEventListener('input', () => {
          const value = +(+slider.value).toFixed(decimals);
          input.value = value;
          clearTimeout(timer);  // at most a few commands a second while the slider moves
          timer = setTimeout(() => setGain(f.name, value), 150);
        });
        main.appendChild(wrap);
      } else {
        wrap.className = 'gain simple';
        // A line may break after each underscore of a long name (kalman_initial_center_std), not inside a word.
        const name = document.createElement('span');
        f.name.split('_').forEach((part, i) => {
          if (i) name.append('_', document.createElement('wbr'));
          name.append(part);
        });
        wrap.appendChild(name);
        if (f.kind === 'boolean') input = Object.assign(document.createElement('input'), { type: 'checkbox' });
        else if (f.kind === 'choice') {
          input = document.createElement('select');
          for (const c of f.choices) input.appendChild(Object.assign(document.createElement('option'), { value: c, textContent: c }));
        } else input = Object.assign(document.createElement('input'), { type: 'number', step: 'any' });
        input.setAttribute('aria-label', f.name);
        wrap.appendChild(input);
        if (MAIN_CHOICES.includes(f.name)) choices.push(wrap); else more.appendChild(wrap);
      }
      input.addEventListener('change', () => {
        let v;
        if (f.kind === 'boolean') v = input.checked;
        else if (f.kind === 'choice') v = input.value;
        else {
          v = Number(input.value);
          if (input.value.trim() === '' || !Number.isFinite(v)) { showMessage(`${f.name}: "${input.value}" is not a number`); return renderGains(); }
        }
        setGain(f.name, v);
      });
      gainInputs[f.name] = { wrap, input, slider, kind: f.kind, range: wrap.querySelector('.range') };
    }
    main.prepend(...choices);
    renderGains();
  }

  function setGain(name, value) { send({ type: 'set_gains', gains: { [name]: value } }); }

  /// A replay shows the gains that were recorded; they are not tunable there.
  function gainsTunable() { return canControl && !(latest && latest.replay && latest.replay.mode === 'replay'); }

  function renderGains() {
    const tunable = gainsTunable();
    for (const [name, g] of Object.entries(gainInputs)) {
      const v = gains[name];
      if (v === undefined) continue;
      if (document.activeElement !== g.input) {
        if (g.kind === 'boolean') g.input.checked = !!v; else g.input.value = fmt(v);
      }
      if (g.slider && document.activeElement !== g.slider) g.slider.value = v;
      g.input.disabled = !tunable;
      if (g.slider) g.slider.disabled = !tunable;
      const flagged = outside.includes(name);
      g.wrap.classList.toggle('outside', flagged);
      if (g.range) g.range.textContent = ranges[name] ? (flagged ? 'outside the proven range ' : 'proven for ') + ranges[name].text : '';
    }
    shownGains = { gains, outside, tunable };
  }

  /// The panel is drawn again only when what it shows changed (hello, a gains event, a replay's recorded change,
  /// a refused value put back), not on every state.
  let shownGains = null;
  function gainsChanged(m) {
    if (!shownGains || shownGains.tunable !== gainsTunable()) return true;
    if ((m.gains_outside_proof || []).join() !== shownGains.outside.join()) return true;
    for (const [name, v] of Object.entries(m.gains)) if (shownGains.gains[name] !== v) return true;
    return false;
  }

  // ---- top and side views ----
  const view = { auto: true, box: null, drag: null };

  function fitCanvas(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.round(canvas.clientWidth * dpr), h = Math.round(canvas.clientHeight * dpr);
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return { w, h, dpr };
  }

  function sceneBounds(m) {
    const xs = [], ys = [];
    const add = (p) => { if (p) { xs.push(p[0]); ys.push(p[1]); } };
    m.agents.forEach(add); (m.agents_true || []).forEach(add); (m.targets_true || []).forEach(add);
    add(m.center_true);
    const c = m.center_estimate;
    xs.push(c[0] - m.radius, c[0] + m.radius); ys.push(c[1] - m.radius, c[1] + m.radius);
    return { x0: Math.min(...xs), x1: Math.max(...xs), y0: Math.min(...ys), y1: Math.max(...ys) };
  }

  function updateAutoFit(m, aspect) {
    const b = sceneBounds(m);
    const pad = 0.12 * Math.max(b.x1 - b.x0, b.y1 - b.y0, 2);
    let want = { x0: b.x0 - pad, x1: b.x1 + pad, y0: b.y0 - pad, y1: b.y1 + pad };
    // Same scale on both axes: widen the narrower side to the canvas's aspect.
    const w = want.x1 - want.x0, h = want.y1 - want.y0;
    if (w / h < aspect) { const d = (h * aspect - w) / 2; want.x0 -= d; want.x1 += d; }
    else { const d = (w / aspect - h) / 2; want.y0 -= d; want.y1 += d; }
    const cur = view.box;
    if (!cur) { view.box = want; return; }
    const contained = want.x0 >= cur.x0 && want.x1 <= cur.x1 && want.y0 >= cur.y0 && want.y1 <= cur.y1;
    const k = contained ? 0.03 : 0.35;  // grow quickly, shrink slowly: a steady picture
    for (const key of ['x0', 'x1', 'y0', 'y1']) cur[key] += (want[key] - cur[key]) * k;
  }

  function niceStep(span, ticks) {
    const raw = span / ticks, p = 10 ** Math.floor(Math.log10(raw)), n = raw / p;
    return (n < 1.5 ? 1 : n < 3.5 ? 2 : n < 7.5 ? 5 : 10) * p;
  }

  function drawGrid(ctx, tx, ty, box, w, h, dpr, xLabel, yLabel) {
    ctx.strokeStyle = COLORS.grid; ctx.fillStyle = COLORS.axis; ctx.lineWidth = 1;
    ctx.font = `${11 * dpr}px system-ui, sans-serif`;
    // About one grid line per 70 px across and 35 px down.
    const sx = niceStep(box.x1 - box.x0, Math.max(2, w / (70 * dpr))), sy = niceStep(box.y1 - box.y0, Math.max(2, h / (35 * dpr)));
    for (let x = Math.ceil(box.x0 / sx) * sx; x <= box.x1; x += sx) {
      ctx.beginPath(); ctx.moveTo(tx(x), 0); ctx.lineTo(tx(x), h); ctx.stroke();
      ctx.fillText(+x.toFixed(6) + '', tx(x) + 3 * dpr, h - 4 * dpr);
    }
    for (let y = Math.ceil(box.y0 / sy) * sy; y <= box.y1; y += sy) {
      ctx.beginPath(); ctx.moveTo(0, ty(y)); ctx.lineTo(w, ty(y)); ctx.stroke();
      ctx.fillText(+y.toFixed(6) + '', 3 * dpr, ty(y) - 3 * dpr);
    }
    ctx.fillText(xLabel, w - 60 * dpr, 14 * dpr); ctx.fillText(yLabel, 40 * dpr, 14 * dpr);
  }

  function dot(ctx, x, y, r, color, fill = true) {
    ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI);
    if (fill) { ctx.fillStyle = color; ctx.fill(); } else { ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.stroke(); }
  }
  function cross(ctx, x, y, r, color) {
    ctx.strokeStyle = color; ctx.lineWidth = 2.5;
    ctx.beginPath(); ctx.moveTo(x - r, y); ctx.lineTo(x + r, y); ctx.moveTo(x, y - r); ctx.lineTo(x, y + r); ctx.stroke();
  }
  function trail(ctx, xs, ys, tx, ty, color) {
    if (xs.len < 2) return;
    // One device pixel wide: Skia draws such a line as a hairline, far cheaper than a 1.5 px stroke (on a
    // CPU-rendered page the 1.5 px trails were about a third of its work at 10x; docs/performance.md).
    ctx.strokeStyle = color; ctx.globalAlpha = 0.55; ctx.lineWidth = 1; ctx.beginPath();
    for (let i = 0; i < xs.len; i++) { const X = tx(xs.at(i)), Y = ty(ys.at(i)); i ? ctx.lineTo(X, Y) : ctx.moveTo(X, Y); }
    ctx.stroke(); ctx.globalAlpha = 1;
  }

  // What the views show: the newest state, or the one a person picked on a live run's plot.
  function shownState() { return inspectState || latest; }

  function drawTop() {
    const canvas = $('top'), ctx = canvas.getContext('2d');
    const { w, h, dpr } = fitCanvas(canvas);
    ctx.clearRect(0, 0, w, h);
    const m = shownState();
    if (!m || m.k === null) return;
    if (view.auto || !view.box) updateAutoFit(m, w / h);
    const box = view.box, scale = w / (box.x1 - box.x0);
    const tx = (x) => (x - box.x0) * scale, ty = (y) => h - (y - box.y0) * scale;
    drawGrid(ctx, tx, ty, box, w, h, dpr, 'x [m]', 'y [m]');
    const b = m.gains.b;
    for (const s of m.targets_true || []) {  // each target with its clearance disc of radius b
      ctx.beginPath(); ctx.arc(tx(s[0]), ty(s[1]), b * scale, 0, 2 * Math.PI);
      ctx.fillStyle = 'rgba(87,96,106,0.07)'; ctx.fill();
      dot(ctx, tx(s[0]), ty(s[1]), 4.5 * dpr, COLORS.tg);
    }
    trail(ctx, trails.cx, trails.cy, tx, ty, COLORS.ce);
    trail(ctx, trails.a1x, trails.a1y, tx, ty, COLORS.a1);
    trail(ctx, trails.a2x, trails.a2y, tx, ty, COLORS.a2);
    const c = m.center_estimate;
    ctx.setLineDash([6 * dpr, 5 * dpr]); ctx.strokeStyle = COLORS.ce; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.arc(tx(c[0]), ty(c[1]), m.radius * scale, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
    // Each agent's point on the circle: agent 1 goes to C_hat - Upsilon, agent 2 to C_hat + Upsilon.
    const u = m.upsilon;
    dot(ctx, tx(c[0] - u[0]), ty(c[1] - u[1]), 6 * dpr, COLORS.a1, false);
    dot(ctx, tx(c[0] + u[0]), ty(c[1] + u[1]), 6 * dpr, COLORS.a2, false);
    if (m.center_true) cross(ctx, tx(m.center_true[0]), ty(m.center_true[1]), 7 * dpr, COLORS.ct);
    if (m.recorded) {  // recorded input: the estimate as recorded, beside the one computed now
      const rc = m.recorded.center_estimate;
      ctx.strokeStyle = '#8250df'; ctx.lineWidth = 2;
      ctx.strokeRect(tx(rc[0]) - 5 * dpr, ty(rc[1]) - 5 * dpr, 10 * dpr, 10 * dpr);
      ctx.setLineDash([3 * dpr, 4 * dpr]);
      ctx.beginPath(); ctx.arc(tx(rc[0]), ty(rc[1]), m.recorded.radius * scale, 0, 2 * Math.PI); ctx.stroke();
      ctx.setLineDash([]);
    }
    cross(ctx, tx(c[0]), ty(c[1]), 7 * dpr, COLORS.ce);
    const a = m.agents_true || m.agents;
    dot(ctx, tx(a[0][0]), ty(a[0][1]), 6 * dpr, COLORS.a1);
    dot(ctx, tx(a[1][0]), ty(a[1][1]), 6 * dpr, COLORS.a2);
  }

  function drawSide() {
    const canvas = $('side'), ctx = canvas.getContext('2d');
    const { w, h, dpr } = fitCanvas(canvas);
    ctx.clearRect(0, 0, w, h);
    const m = shownState();
    if (!m || m.k === null || !view.box) return;
    const a = m.agents_true || m.agents;
    const zs = [a[0][2], a[1][2], m.center_estimate[2], ...(m.targets_true || []).map((s) => s[2])];
    const z0 = Math.min(...zs) - 0.5, z1 = Math.max(...zs) + 0.5;
    const box = { x0: view.box.x0, x1: view.box.x1, y0: z0, y1: z1 };
    const tx = (x) => (x - box.x0) * w / (box.x1 - box.x0), ty = (z) => h - (z - z0) * h / (z1 - z0);
    drawGrid(ctx, tx, ty, box, w, h, dpr, 'x [m]', 'z [m]');
    for (const s of m.targets_true || []) dot(ctx, tx(s[0]), ty(s[2]), 4 * dpr, COLORS.tg);
    if (m.center_true) cross(ctx, tx(m.center_true[0]), ty(m.center_true[2]), 6 * dpr, COLORS.ct);
    cross(ctx, tx(m.center_estimate[0]), ty(m.center_estimate[2]), 6 * dpr, COLORS.ce);
    dot(ctx, tx(a[0][0]), ty(a[0][2]), 5 * dpr, COLORS.a1);
    dot(ctx, tx(a[1][0]), ty(a[1][2]), 5 * dpr, COLORS.a2);
  }

  function installPanZoom() {
    const canvas = $('top');
    canvas.addEventListener('wheel', (ev) => {
      if (!view.box) return;
      ev.preventDefault();
      view.auto = false;
      const r = canvas.getBoundingClientRect(), f = Math.exp(ev.deltaY * 0.0015), b = view.box;
      const px = b.x0 + (ev.clientX - r.left) / r.width * (b.x1 - b.x0);
      const py = b.y1 - (ev.clientY - r.top) / r.height * (b.y1 - b.y0);
      view.box = { x0: px + (b.x0 - px) * f, x1: px + (b.x1 - px) * f, y0: py + (b.y0 - py) * f, y1: py + (b.y1 - py) * f };
      dirty = true;
    }, { passive: false });
    canvas.addEventListener('pointerdown', (ev) => { if (view.box) { view.drag = { x: ev.clientX, y: ev.clientY }; canvas.setPointerCapture(ev.pointerId); } });
    canvas.addEventListener('pointermove', (ev) => {
      if (!view.drag) return;
      view.auto = false;
      const r = canvas.getBoundingClientRect(), b = view.box;
      const dx = (ev.clientX - view.drag.x) / r.width * (b.x1 - b.x0), dy = (ev.clientY - view.drag.y) / r.height * (b.y1 - b.y0);
      view.box = { x0: b.x0 - dx, x1: b.x1 - dx, y0: b.y0 + dy, y1: b.y1 + dy };
      view.drag = { x: ev.clientX, y: ev.clientY };
      dirty = true;
    });
    canvas.addEventListener('pointerup', () => { view.drag = null; });
    canvas.addEventListener('dblclick', () => { view.auto = true; view.box = null; dirty = true; });
  }

  // ---- plots (uPlot) ----
  // Every step of the run; x in steps or seconds; hover shows every series at the cursor; drag zooms x (and y when
  // the drag is tall), and the zoom stays while playing until "follow" is ticked again (or double-click, or f).
  const plots = {};
  const plotDefs = () => [
    ['plot-as', 'AS error', ['|e|', '|e_1|', '|e_2|'], [COLORS.ink, COLORS.a1, COLORS.a2], []],
    ['plot-radius', 'Radius and clearance', ['r(k)', 'max d_j', 'clearance', 'b'], [COLORS.ce, '#b08800', COLORS.ct, COLORS.tg],
     [null, [4, 3], null, [2, 4]]],
    ['plot-center', 'Centre estimation error', ['|e_s|', '|C_hat now - recorded|'], [COLORS.ct, '#8250df'], []],
  ];
  // clearance_under_b, input_rejected, range_frozen, range_jump, range_off_track
  const FAULT_BITS = (1 << 5) | (1 << 7) | (1 << 8) | (1 << 9) | (1 << 17);
  const plotOptions = { follow: true, skipStart: false, logY: false, xUnit: 'k' };
  let zoom = null;         // {x: [min, max], y: {id: [min, max]}} while zoomed
  let syncing = false;

  function xs() { return plotOptions.xUnit === 't' ? series.t : series.k; }
  const SKIP_STEPS = 50;

  // y from the data in view, without the start transient when asked (and when there is more than it).
  function yRange(u, min, max) {
    const x = u.data[0];
    const none = plotOptions.logY ? [1e-3, 1] : [0, 1];  // a log scale must never be given 0 (its ticks never end)
    if (!x || !x.length) return none;
    const lo = u.scales.x.min ?? -Infinity, hi = u.scales.x.max ?? Infinity;
    let i0 = 0;
    // Past the start transient, unless the view is all inside it (a zoom on the first steps).
    if (plotOptions.skipStart && x.length > SKIP_STEPS + 10 && hi > x[SKIP_STEPS]) i0 = SKIP_STEPS;
    let a = Infinity, b = -Infinity;
    for (let s = 1; s < u.data.length; s++) {
      if (u.series[s] && u.series[s].show === false) continue;
      const col = u.data[s];
      for (let i = i0; i < x.length; i++) {
        if (x[i] < lo || x[i] > hi) continue;
        const v = col[i];
        if (v === null || v === undefined || !Number.isFinite(v)) continue;
        if (plotOptions.logY && v <= 0) continue;
        if (v < a) a = v;
        if (v > b) b = v;
      }
    }
    if (a === Infinity) return none;
    if (plotOptions.logY) return [Math.max(a / 1.5, 1e-9), Math.max(b * 1.5, 1e-8)];
    const pad = (b - a) * 0.08 || Math.abs(b) * 0.1 || 0.1;
    return [Math.min(0, a) === 0 && a >= 0 ? Math.max(0, a - pad) : a - pad, b + pad];
  }

  function makePlot(id, title, names, colors, dashes) {
    const el = $(id);
    el.innerHTML = '';
    const opts = {
      title, width: Math.max(300, el.clientWidth), height: PLOT_HEIGHT,
      scales: { x: { time: false }, y: { distr: plotOptions.logY ? 3 : 1, range: yRange } },
      legend: { live: true },
      cursor: { sync: { key: 'encircle-plots', setSeries: false }, drag: { x: true, y: true, uni: 40, setScale: false } },
      hooks: { draw: [drawMarks], setSelect: [onZoom] },
      axes: [{ label: plotOptions.xUnit === 't' ? 't (s)' : 'k (step)', stroke: COLORS.ink, grid: { stroke: COLORS.grid }, ticks: { stroke: COLORS.grid } },
             { label: 'm', size: 56, stroke: COLORS.ink, grid: { stroke: COLORS.grid }, ticks: { stroke: COLORS.grid } }],
      series: [{ label: plotOptions.xUnit === 't' ? 't' : 'k' },
               ...names.map((n, i) => ({ label: n, stroke: colors[i], width: 1.5, dash: dashes[i] || undefined, spanGaps: false }))],
    };
    plots[id] = new uPlot(opts, [[], ...names.map(() => [])], el);
    const u = plots[id];
    u.over.addEventListener('dblclick', () => setFollow(true));
    // The wheel zooms x around the cursor; shift + wheel (or a sideways wheel) pans. Either stops following.
    u.over.addEventListener('wheel', (ev) => {
      ev.preventDefault();
      const x = u.data[0];
      if (!x.length) return;
      const min = u.scales.x.min, max = u.scales.x.max, span = max - min;
      if (!(span > 0)) return;
      const pan = ev.shiftKey || Math.abs(ev.deltaX) > Math.abs(ev.deltaY);
      let lo, hi;
      if (pan) {
        const d = ((ev.shiftKey ? ev.deltaY : ev.deltaX) / 500) * span;
        lo = min + d; hi = max + d;
      } else {
        const at = u.posToVal(ev.offsetX, 'x'), f = Math.exp(ev.deltaY * 0.002);
        lo = at - (at - min) * f; hi = at + (max - at) * f;
      }
      zoom = zoom || { y: {} };
      zoom.x = [lo, hi];
      setFollow(false);
      applyZoom();
    }, { passive: false });
    // A click (no drag) on a replay's plot seeks there.
    u.over.addEventListener('click', () => {
      if (u.select.width > 2 || u.cursor.idx === null || u.cursor.idx === undefined) return;
      const k = series.k[u.cursor.idx];
      if (k === undefined) return;
      const isReplay = latest && latest.replay && latest.replay.mode === 'replay';
      if (isReplay) {
        if (canControl) send({ type: 'control', action: 'seek', value: k });
        inspectAt = null;
      } else {
        inspect(k);
      }
      renderInspect(true);
    });
  }

  function makePlots() {
    for (const [id, title, names, colors, dashes] of plotDefs()) {
      if (plots[id]) plots[id].destroy();
      makePlot(id, title, names, colors, dashes);
    }
    plottedVersion = -1;
    dirty = true;
  }

  // A drag on one plot zooms every plot's x (and its own y).
  function onZoom(u) {
    if (syncing || u.select.width < 3) return;
    const x0 = u.posToVal(u.select.left, 'x'), x1 = u.posToVal(u.select.left + u.select.width, 'x');
    zoom = zoom || { y: {} };
    zoom.x = [Math.min(x0, x1), Math.max(x0, x1)];
    if (u.select.height > 3 && u.select.height < u.bbox.height / devicePixelRatio - 3) {
      const id = Object.keys(plots).find((k) => plots[k] === u);
      const y0 = u.posToVal(u.select.top + u.select.height, 'y'), y1 = u.posToVal(u.select.top, 'y');
      zoom.y[id] = [Math.min(y0, y1), Math.max(y0, y1)];
    }
    u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
    setFollow(false);
    applyZoom();
  }

  function applyZoom() {
    if (!zoom) return;
    syncing = true;
    for (const [id, p] of Object.entries(plots)) {
      p.batch(() => {
        p.setScale('x', { min: zoom.x[0], max: zoom.x[1] });
        if (zoom.y[id]) p.setScale('y', { min: zoom.y[id][0], max: zoom.y[id][1] });
      });
    }
    syncing = false;
  }

  function setFollow(on) {
    plotOptions.follow = on;
    $('follow').checked = on;
    if (on) zoom = null;
    plottedVersion = -1;
    dirty = true;
  }

  // The step on screen as a dashed line, and where faults were flagged as red ticks under the x axis.
  function drawMarks(u) {
    const x = u.data[0];
    if (!x.length) return;
    const ctx = u.ctx, top = u.bbox.top, bottom = u.bbox.top + u.bbox.height, left = u.bbox.left, right = left + u.bbox.width;
    ctx.save();
    if (series.flags.length === x.length) {
      ctx.strokeStyle = '#cf222e';
      ctx.lineWidth = 2;
      ctx.beginPath();
      for (let i = 0; i < x.length; i++) {
        if (!(series.flags[i] & FAULT_BITS)) continue;
        const px = Math.round(u.valToPos(x[i], 'x', true));
        if (px < left || px > right) continue;
        // Below the plot's box, where no line is drawn: agent 2's red line along the bottom does not hide them.
        ctx.moveTo(px, bottom); ctx.lineTo(px, bottom + 6 * devicePixelRatio);
      }
      ctx.stroke();
    }
    const k = inspectAt !== null ? inspectAt : latest && latest.k;
    if (k !== null && k !== undefined) {
      const at = plotOptions.xUnit === 't' ? series.t[indexOfK(k)] : k;
      const px = Math.round(u.valToPos(at, 'x', true));
      if (px >= left && px <= right) {
        ctx.strokeStyle = inspectAt !== null ? '#9a6700' : '#8250df';
        ctx.lineWidth = 1;
        ctx.setLineDash([3, 3]);
        ctx.beginPath(); ctx.moveTo(px, top); ctx.lineTo(px, bottom); ctx.stroke();
      }
    }
    ctx.restore();
  }

  function indexOfK(k) {
    const a = series.k;
    let lo = 0, hi = a.length - 1;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (a[mid] < k) lo = mid + 1; else hi = mid; }
    return lo;
  }

  let bLine = [];  // the b line of the radius plot, rebuilt when the run grows or b changes
  function drawPlots() {
    if (dataVersion === plottedVersion) {  // nothing new to plot: only the cursor moved (a replay)
      if (latest && latest.k !== plottedK) { plottedK = latest.k; for (const p of Object.values(plots)) p.redraw(false, false); }
      return;
    }
    plottedVersion = dataVersion;
    plottedK = latest ? latest.k : null;
    const x = xs();
    const b = latest && latest.gains ? latest.gains.b : null;
    if (bLine.length !== x.length || bLine.b !== b) { bLine = x.map(() => b); bLine.b = b; }
    const reset = plotOptions.follow || !zoom;
    plots['plot-as'].setData([x, series.e, series.e1, series.e2], reset);
    plots['plot-radius'].setData([x, series.r, series.req, series.clr, bLine], reset);
    plots['plot-center'].setData([x, series.es, series.diff], reset);
    if (!reset) applyZoom();
  }

  // A live run's step k in the views and the Inspect panel, while the run goes on; the nearest state received.
  function inspect(k) {
    let best = null;
    for (const [sk, st] of seen) if (best === null || Math.abs(sk - k) < Math.abs(best.k - k)) best = st;
    if (!best || (latest && best.k === latest.k)) return stopInspecting();
    inspectAt = k;
    inspectState = best;
    $('viewing').hidden = false;
    $('viewing').textContent = `viewing k = ${best.k}${best.k !== k ? ` (the received state nearest ${k})` : ''} · the run goes on ` +
      '(the readout shows its newest step) · press f or click here to return';
    dirty = true;
  }
  function stopInspecting() {
    inspectAt = null;
    inspectState = null;
    $('viewing').hidden = true;
    dirty = true;
    plottedVersion = -1;
  }

  // ---- export ----
  // A log source can be downloaded whole from the server (GET /api/logs/NAME, with the token when one is needed).
  function updateLogLink(source) {
    const a = $('export-log');
    a.hidden = !(source && source.kind === 'log');
    if (a.hidden) return;
    const token = new URLSearchParams(location.search).get('token');
    a.href = `/api/logs/${encodeURIComponent(source.name)}` + (token ? `?token=${encodeURIComponent(token)}` : '');
    a.download = source.name;
  }
  function download(name, href) {
    const a = Object.assign(document.createElement('a'), { href, download: name });
    document.body.appendChild(a); a.click(); a.remove();
  }
  function baseName() { return (hello ? hello.source.name.replace(/\.(jsonl|mcap)$/, '') : 'encircle') + `-run${runId}`; }

  function exportPng() {
    const canvases = Object.values(plots).map((p) => p.ctx.canvas);
    const w = Math.max(...canvases.map((c) => c.width)), titleH = 22 * devicePixelRatio;
    const out = document.createElement('canvas');
    out.width = w; out.height = canvases.reduce((h, c) => h + c.height + titleH, 0);
    const ctx = out.getContext('2d');
    ctx.fillStyle = COLORS.panel; ctx.fillRect(0, 0, out.width, out.height);
    ctx.fillStyle = COLORS.ink; ctx.font = `${13 * devicePixelRatio}px system-ui, sans-serif`;
    let y = 0;
    plotDefs().forEach(([id, title], i) => {
      ctx.fillText(title + (i === 0 && hello ? ` · ${hello.source.name} · run ${runId}` : ''), 8, y + titleH - 6);
      ctx.drawImage(canvases[i], 0, y + titleH);
      y += titleH + canvases[i].height;
    });
    const url = out.toDataURL('image/png');
    window.encircle.lastExport = { kind: 'png', url };
    download(baseName() + '.png', url);
  }

  function exportCsv() {
    const cols = [['k', series.k], ['t', series.t], ['as_error_norm', series.e], ['agent1_error_norm', series.e1],
                  ['agent2_error_norm', series.e2], ['radius', series.r], ['radius_requirement', series.req],
                  ['clearance', series.clr], ['center_error_norm', series.es], ['estimate_difference', series.diff],
                  ['flags', series.flags]];
    const lines = [cols.map((c) => c[0]).join(',')];
    for (let i = 0; i < series.k.length; i++) lines.push(cols.map(([, c]) => (c[i] === null || c[i] === undefined ? '' : c[i])).join(','));
    const text = lines.join('\n') + '\n';
    window.encircle.lastExport = { kind: 'csv', text };
    download(baseName() + '.csv', URL.createObjectURL(new Blob([text], { type: 'text/csv' })));
  }

  // ---- inspect: the raw values of the step on screen, or of the one clicked in a plot ----
  let inspectAt = null, inspectShown = 0;
  function renderInspect(force = false) {
    const el = $('inspect-body');
    if (!el || !latest || latest.k === null) return;
    const now = performance.now();
    if (!force && (now - inspectShown < 250 || !$('inspect').open)) return;  // at most 4 times a second
    inspectShown = now;
    const v3 = (a) => (a ? '[' + a.map((x) => (+x).toFixed(3)).join(', ') + ']' : '–');
    const rows = [];
    const m = inspectState || latest;
    if (inspectState) rows.push(['viewing', `k = ${m.k}, a received state (the run is at k = ${latest.k})`]);
    rows.push(['k, t', `${m.k}, ${m.t.toFixed(2)} s`]);
    rows.push(['flags', m.flags.join(', ') || 'none']);
    rows.push(['upsilon', v3(m.upsilon)]);
    rows.push(['agents', `${v3(m.agents[0])} ${v3(m.agents[1])}`]);
    rows.push(['C_hat, h_hat', `${v3(m.center_estimate)} ${v3(m.displacement_prediction)}`]);
    if (m.center_true) rows.push(['C (truth)', v3(m.center_true)]);
    rows.push(['AS error e', v3(m.as_error)]);
    if (m.commands) rows.push(['commands u_1, u_2', `${v3(m.commands[0])} ${v3(m.commands[1])}`]);
    if (m.ranges) rows.push(['ranges l_1j; l_2j', m.ranges.map((r) => r.map((l) => (l === null ? 'missing' : l.toFixed(3))).join(', ')).join('; ')]);
    rows.push(['gains', Object.entries(m.gains).map(([n, x]) => `${n} ${typeof x === 'number' ? fmt(x) : x}`).join(' · ')]);
    if (m.source_status) rows.push(['source', JSON.stringify(m.source_status)]);
    el.innerHTML = rows.map(([a, b]) => `<tr><th>${esc(a)}</th><td>${esc(b)}</td></tr>`).join('');
  }

  // Text from the network (a refused pose's reason, a camera's name) goes into markup escaped.
  const esc = (s) => String(s).replace(/[&<>"']/g, (ch) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[ch]));
  // What a rig's pose streams delivered and refused; the latest refusal in the tooltip.
  function posesSpan(p) {
    const refused = p.malformed + p.unknown_body + p.duplicate + p.out_of_order;
    const silent = p.silent && p.silent.length ? ` · <span class="bad">silent: ${p.silent.map(esc).join(', ')}</span>` : '';
    return `<span data-status="poses" title="${p.last_error ? esc(p.last_error) : ''}">poses <b>${p.used}</b>` +
      `${refused ? ` · <span class="bad">${refused} refused</span>` : ''}${p.late ? ` · ${p.late} late` : ''}${silent}</span>`;
  }

  function drawReadout() {
    const m = latest;
    const el = $('readout');
    if (!m) { el.textContent = 'waiting for the first step…'; return; }
    if (m.k === null) waitingReadout(m, el);
    else stepReadout(m, el);
    renderReplayBar(m);
    const rec = $('record');
    rec.hidden = !!(m.replay && m.replay.mode === 'replay');
    rec.classList.toggle('on', !!m.recording);
    rec.textContent = m.recording ? '■ Stop recording' : '● Record';
    const format = $('record-format');
    format.hidden = rec.hidden;
    format.disabled = !canControl || !!m.recording;  // a recording keeps the format it began with
    const speedValue = m.speed === 0 ? 'max' : String(m.speed);
    const speedSelect = $('speed');
    if (document.activeElement !== speedSelect && [...speedSelect.options].some((o) => o.value === speedValue))
      speedSelect.value = speedValue;
    const play = m.finished ? 'finished' : m.playing ? `playing ${m.speed === 0 ? 'max' : m.speed + '×'}` : 'paused';
    if (!document.body.classList.contains('offline')) $('status').textContent = `${hello ? hello.source.name : ''} · ${play}` + (m.recording ? ` · recording ${m.recording.file}` : '');
  }

  // A live rig before step 0: nothing computed yet, only what has arrived.
  function waitingReadout(m, el) {
    const p = m.source_status && m.source_status.poses;
    const who = p && p.silent && p.silent.length ? p.silent.map(esc).join(', ') : 'every body';
    const cam = m.source_status && m.source_status.cameras;
    let html = p ? `<span class="bad" data-status="waiting">waiting for poses from ${who}</span>${posesSpan({ ...p, silent: [] })}` : '';
    // A camera rig's step 0 also waits for an image from every camera; its warning says which one and why.
    if (cam && cam.warning) html += `<span class="bad" data-status="waiting-cameras">waiting for the cameras: ${esc(cam.warning)}</span>`;
    if (html) el.innerHTML = html;
    else el.textContent = 'waiting for the first step…';
  }

  function stepReadout(m, el) {
    const f = (v, d = 3) => (v === null || v === undefined || !Number.isFinite(v) ? '–' : v.toFixed(d));
    const est = m.errors_from_truth ? '' : ' (est.)';
    const under = m.clearance !== null && m.clearance < m.gains.b;
    el.innerHTML = `<span>k <b>${m.k}</b>${m.length > 0 ? ' / ' + m.length : ''}</span>` +
      `<span>|e|${est} <b>${f(m.as_error_norm)}</b> m</span><span>r <b>${f(m.radius, 2)}</b> m</span>` +
      `<span>|e_s| <b>${f(m.center_error_norm)}</b> m</span>` +
      `<span class="${under ? 'bad' : ''}">clearance <b>${f(m.clearance)}</b> m${under ? ' &lt; b' : ''}</span>` +
      `<span>${m.flags.includes('agent1_saturated') || m.flags.includes('agent2_saturated') ? 'speed-limited' : ''}</span>` +
      // The clearance guard (docs/decisions.md "Clearance by construction"): steering round the targets, or b not claimed.
      (m.flags.includes('steered_clear') ? '<span data-flag="steered_clear">steering round the targets</span>' : '') +
      (m.flags.includes('clearance_not_assured') ? '<span class="bad" data-flag="clearance_not_assured" ' +
        'title="no radius or steering keeps b at the next step, a target has no known place, or nothing yet bounds the targets\' step">' +
        'b not assured next step</span>' : '');
    // Sensor faults: ranges the range screen caught frozen or jumping, and ranges from images far off their tracks.
    const faults = m.sensor_faults || {};
    for (const [flag, count, label] of [['range_frozen', faults.range_frozen_steps, 'frozen range'],
      ['range_jump', faults.range_jump_steps, 'range jump'],
      ['range_off_track', faults.range_off_track_steps, 'off-track range']]) {
      const now = m.flags.includes(flag);
      if (now || count) el.innerHTML += `<span class="${now ? 'bad' : ''}" data-fault="${flag}">${label}${now ? ' now' : ''}` +
        `${count ? ` · ${count} step${count === 1 ? '' : 's'}` : ''}</span>`;
    }
    // A rig's inputs and outputs: what arrived, what was refused, and any warning (a stalled camera).
    const st = m.source_status;
    if (st) {
      const p = st.poses, cam = st.cameras, out = st.commands;
      if (p) el.innerHTML += posesSpan(p);
      if (m.flags.includes('input_rejected')) el.innerHTML += '<span class="bad" data-status="waiting">agent position unknown</span>';
      if (cam) el.innerHTML += `<span data-status="cameras" class="${cam.warning ? 'bad' : ''}" title="${cam.warning ? esc(cam.warning) : ''}">` +
        `images <b>${cam.frames}</b> · markers ${cam.sightings}${cam.frames_missing ? ` · ${cam.frames_missing} missing` : ''}` +
        (cam.not_seen || []).map((names, i) => names.length ? ` · <span class="bad">agent ${i + 1} sees no ${names.map(esc).join(', ')}</span>` : '').join('') +
        (cam.stream_breaks ? ` · <span class="bad">${cam.stream_breaks} stream break${cam.stream_breaks === 1 ? '' : 's'}</span>` : '') +
        (cam.wrong_size ? ` · <span class="bad">${cam.wrong_size} images of the wrong size</span>` : '') +
        (cam.warning ? ` · <span class="bad" data-status="camera-warning">${esc(cam.warning)}</span>` : '') +
        '</span>';
      if (out) el.innerHTML += `<span data-status="commands">commands sent <b>${out.sent}</b>${out.failed ? ` · <span class="bad">${out.failed} failed</span>` : ''}</span>`;
    }
    if (m.recorded) el.innerHTML += `<span>recorded |e| <b>${f(m.recorded.as_error_norm)}</b> m</span>` +
      `<span>|C_hat now − recorded| <b>${f(m.recorded.estimate_difference)}</b> m</span>`;
  }

  let scrubbing = false;
  function renderReplayBar(m) {
    const bar = $('replay-bar');
    bar.hidden = !m.replay;
    if (!m.replay) return;
    const isReplay = m.replay.mode === 'replay';
    $('replay-mode').textContent = isReplay ? 'replay' : 'recorded input';
    const scrub = $('scrub');
    scrub.max = Math.max(0, m.replay.frames - 1);
    if (!scrubbing) scrub.value = m.replay.position;
    scrub.disabled = !isReplay || !canControl;
    $('loop-label').hidden = !isReplay;
    $('loop').checked = !!m.replay.loop;
    $('scrub-label').textContent = `k ${m.k} · frame ${m.replay.position + 1} / ${m.replay.frames} · ${m.replay.log}`;
  }

  // The views follow every state; the plots and the text at most 10 times a second (a plot of the whole run
  // redrawn 30 times a second is most of the page's work, and the eye does not read faster).
  const SLOW_MS = 100;
  let slowDrawn = 0, slowDirty = false;
  function frame(now) {
    if (dirty) {
      dirty = false;
      slowDirty = true;
      drawTop(); drawSide();
      if (gainsDirty) { gainsDirty = false; renderGains(); }
    }
    if (slowDirty && (now - slowDrawn >= SLOW_MS || plottedVersion === -1)) {
      slowDirty = false;
      slowDrawn = now;
      drawPlots(); drawReadout(); renderInspect();
      if (window.encircleView3d) window.encircleView3d.draw(shownState(), trails);  // web/view3d.js, 10 times a second
    }
    requestAnimationFrame(frame);
  }

  // ---- controls ----
  function wireControls() {
    for (const action of ['play', 'pause', 'step', 'reset'])
      $(action).addEventListener('click', () => send({ type: 'control', action }));
    $('speed').addEventListener('change', () => {
      const v = $('speed').value;
      send({ type: 'control', action: 'speed', value: v === 'max' ? 'max' : Number(v) });
    });
    $('source').addEventListener('change', () => send({ type: 'select_source', source: sourceCommand($('source').value) }));
    $('upload').addEventListener('change', async () => {
      const file = $('upload').files[0];
      if (!file) return;
      const token = new URLSearchParams(location.search).get('token');
      const url = `/api/logs?name=${encodeURIComponent(file.name)}` + (token ? `&token=${encodeURIComponent(token)}` : '');
      try {
        const res = await fetch(url, { method: 'POST', body: file });
        const text = await res.text();
        let body = {};
        try { body = JSON.parse(text); } catch (e) { body = { error: text.trim() }; }
        if (res.status === 201) {
          showMessage(`Uploaded ${body.name}: ${body.frames} frames` + (body.warning ? ` (${body.warning})` : ''), 'info');
          send({ type: 'list' });
        } else {
          showMessage(`Upload of ${file.name} refused: ${body.error || res.statusText}`);
        }
      } catch (e) {
        showMessage(`Upload of ${file.name} failed: ${e.message}`);
      }
      $('upload').value = '';
    });
    $('record').addEventListener('click', () => {
      const on = !(latest && latest.recording);
      send(on ? { type: 'control', action: 'record', value: true, format: $('record-format').value } : { type: 'control', action: 'record', value: false });
    });
    $('loop').addEventListener('change', () => send({ type: 'control', action: 'loop', value: $('loop').checked }));
    const scrub = $('scrub');
    let seekTimer = null;
    const seekTo = () => {
      const frameIndex = Number(scrub.value);
      const r = latest && latest.replay;
      // The scrubber moves over frames; seek takes a step, which is first_k + index for a log of consecutive steps.
      send({ type: 'control', action: 'seek', value: (r ? r.first_k : 0) + frameIndex });
    };
    scrub.addEventListener('input', () => { scrubbing = true; clearTimeout(seekTimer); seekTimer = setTimeout(seekTo, 120); });
    scrub.addEventListener('change', () => { clearTimeout(seekTimer); seekTo(); scrubbing = false; });
    const themeButton = $('theme');
    const showTheme = () => { themeButton.textContent = `theme: ${theme}`; };
    showTheme();
    themeButton.addEventListener('click', () => {
      theme = THEMES[(THEMES.indexOf(theme) + 1) % THEMES.length];
      applyTheme(theme); showTheme(); makePlots();
    });
    matchMedia('(prefers-color-scheme: dark)').addEventListener('change', () => { if (theme === 'auto') { readColors(); makePlots(); } });
    $('retry').addEventListener('click', () => { clearTimeout(retryTimer); retries = 0; connect(); });
    $('follow').addEventListener('change', () => setFollow($('follow').checked));
    $('skip-start').addEventListener('change', () => { plotOptions.skipStart = $('skip-start').checked; plottedVersion = -1; dirty = true; });
    $('log-y').addEventListener('change', () => { plotOptions.logY = $('log-y').checked; zoom = null; makePlots(); });
    $('x-unit').addEventListener('change', () => { plotOptions.xUnit = $('x-unit').value; zoom = null; makePlots(); });
    $('export-png').addEventListener('click', exportPng);
    $('viewing').addEventListener('click', stopInspecting);
    $('export-csv').addEventListener('click', exportCsv);
    $('inspect').addEventListener('toggle', () => renderInspect(true));
    // Keyboard: space play/pause, right arrow one step (a frame in a replay), left arrow a frame back (replays),
    // r reset, f fit (the top view and the plots back to following the run).
    document.addEventListener('keydown', (ev) => {
      const t = ev.target;
      if (ev.ctrlKey || ev.metaKey || ev.altKey || (t && (t.tagName === 'INPUT' || t.tagName === 'SELECT' || t.tagName === 'TEXTAREA'))) return;
      const isReplay = latest && latest.replay && latest.replay.mode === 'replay';
      if (ev.key === ' ') send({ type: 'control', action: latest && latest.playing ? 'pause' : 'play' });
      else if (ev.key === 'ArrowRight') send({ type: 'control', action: 'step' });
      else if (ev.key === 'ArrowLeft' && isReplay && latest.k > latest.replay.first_k) send({ type: 'control', action: 'seek', value: latest.k - 1 });
      else if (ev.key === 'r') send({ type: 'control', action: 'reset' });
      else if (ev.key === 'f') { view.auto = true; view.box = null; stopInspecting(); setFollow(true); }
      else return;
      ev.preventDefault();
    });
    const resizePlots = () => {
      for (const [id, p] of Object.entries(plots)) p.setSize({ width: Math.max(300, $(id).clientWidth), height: PLOT_HEIGHT });
      dirty = true;
    };
    window.addEventListener('resize', resizePlots);
    // The views panel is resizable (its corner); the width a person gives it is kept in local storage.
    const views = document.querySelector('section.views'), main = document.querySelector('main');
    const setViewsWidth = (w) => { main.style.setProperty('--views-width', w); views.style.width = w; };
    try { const w = localStorage.getItem('encircle.viewsWidth'); if (w && /^\d+px$/.test(w)) setViewsWidth(w); } catch (e) { /* storage off */ }
    let resizeTimer = null;
    new ResizeObserver(() => {
      if (!views.style.width) return;  // only a width the person set, not the window's
      main.style.setProperty('--views-width', views.style.width);
      try { localStorage.setItem('encircle.viewsWidth', views.style.width); } catch (e) { /* storage off */ }
      clearTimeout(resizeTimer);
      resizeTimer = setTimeout(resizePlots, 50);
    }).observe(views);
  }

  // ---- cameras ----
  // A camera source's images come from GET /api/camera/N.jpg (docs/protocol.md): asked for twice a second while
  // the panel is open and the page is seen, one request per camera at a time, so a slow link never piles them up.
  // The server encodes images only while someone asks.
  const cameraBusy = [false, false], cameraUrls = [null, null];
  function hasCameras() { return !!(hello && hello.source && hello.source.cameras); }
  async function pollCamera(i) {
    if (cameraBusy[i]) return;
    cameraBusy[i] = true;
    const caption = $(`camera${i + 1}-caption`);
    try {
      const r = await fetch(`/api/camera/${i + 1}.jpg`, { cache: 'no-store' });
      if (r.status === 204) { caption.textContent = `agent ${i + 1}: no image yet`; return; }
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      const t = Number(r.headers.get('X-Encircle-Time'));
      const blob = await r.blob();
      if (!hasCameras()) return;  // the source changed while the image came
      const url = URL.createObjectURL(blob);
      $(`camera${i + 1}`).src = url;
      if (cameraUrls[i]) URL.revokeObjectURL(cameraUrls[i]);
      cameraUrls[i] = url;
      const cam = latest && latest.source_status && latest.source_status.cameras;
      const missing = cam && cam.not_seen && cam.not_seen[i] && cam.not_seen[i].length ? ` · not seen: ${cam.not_seen[i].join(', ')}` : '';
      caption.textContent = `agent ${i + 1} · t = ${Number.isFinite(t) ? t.toFixed(1) : '?'} s${missing}`;
    } catch (e) {
      caption.textContent = `agent ${i + 1}: image not available (${e.message})`;
    } finally {
      cameraBusy[i] = false;
    }
  }
  function pollCameras() {
    const panel = $('cameras');
    const show = hasCameras();
    if (panel.hidden === show) {
      panel.hidden = !show;
      if (!show) for (let i = 0; i < 2; ++i) {
        $(`camera${i + 1}`).removeAttribute('src');
        if (cameraUrls[i]) { URL.revokeObjectURL(cameraUrls[i]); cameraUrls[i] = null; }
        $(`camera${i + 1}-caption`).textContent = `agent ${i + 1}: waiting for an image`;
      }
    }
    if (show && panel.open && !document.hidden && ws && ws.readyState === WebSocket.OPEN) { pollCamera(0); pollCamera(1); }
  }
  setInterval(pollCameras, 500);

  makePlots();
  installPanZoom();
  wireControls();
  connect();
  requestAnimationFrame(frame);
  // For tests and the curious: the latest state as received.
  window.encircle = { latest: () => latest, hello: () => hello, send, plotted: () => series.k.length,
                      plotData: (id) => plots[id].data, flags: () => series.flags,
                      xPos: (id, x) => plots[id].valToPos(x, 'x', true), plotBox: (id) => plots[id].bbox,
                      scale: (id, key = 'x') => ({ min: plots[id].scales[key].min, max: plots[id].scales[key].max }),
                      shown: () => shownState(), lastExport: null };
})();
