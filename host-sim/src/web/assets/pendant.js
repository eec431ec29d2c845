// The teaching pendant's page. The server holds the state; this draws what it sends (one
// server-sent event per change) and posts the teacher's answers. Plain JavaScript, no
// libraries, nothing fetched from elsewhere.
'use strict';

(() => {
  const SVG = 'http://www.w3.org/2000/svg';
  const ACTIONS = ['up', 'right', 'down', 'left', 'stay'];
  const DELTA = { up: [-1, 0], right: [0, 1], down: [1, 0], left: [0, -1], stay: [0, 0] };
  const ARROW = { up: '↑', right: '→', down: '↓', left: '←', stay: '•' };
  const WORDS = { up: 'up', right: 'right', down: 'down', left: 'left', stay: 'stay' };
  const COLOUR_NAMES = ['floor', 'blue room', 'orange room', 'yellow room', 'goal'];
  const ROOM_STROKE = ['#c9ced6', '#4a7fd6', '#f08c2e', '#f2cf3a', '#3fa34d'];
  const KEYS = {
    ArrowUp: 'up', w: 'up', ArrowLeft: 'left', a: 'left', ArrowDown: 'down', s: 'down',
    ArrowRight: 'right', d: 'right', x: 'stay',
  };
  const SCORE_KEYS = { 1: -2, 2: -1, 3: 0, 4: 1, 5: 2 };
  const CELL = 100;

  const token = new URLSearchParams(location.search).get('token') || '';
  // One id per tab: it survives a reload (so the tab keeps teaching), a new tab draws its own.
  // Random hex (crypto.randomUUID needs a secure context, which plain http on a lab
  // network is not).
  const hex = (n) => {
    const bytes = new Uint8Array(n);
    crypto.getRandomValues(bytes);
    return Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('');
  };
  const client = sessionStorage.getItem('tutelage-client') || hex(16);
  sessionStorage.setItem('tutelage-client', client);
  // One id per load of the page: what its live stream is, and what it says when it leaves.
  const load = hex(8);
  const api = (path) => `${path}?token=${encodeURIComponent(token)}&client=${client}`;

  const $ = (id) => document.getElementById(id);
  const el = (tag, attrs, parent) => {
    const e = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
    if (parent) parent.appendChild(e);
    return e;
  };

  let state = null;
  let role = '';
  let teaching = true;
  let built = false;
  let showValues = false;
  let quitArmed = false;
  let source = null;

  const rowCol = (s) => [Math.floor(s / state.world.cols), s % state.world.cols];
  const centre = (s) => {
    const [r, c] = rowCol(s);
    return [c * CELL + CELL / 2, r * CELL + CELL / 2];
  };
  const fmt = (x, d) => (x >= 0 ? '+' : '−') + Math.abs(x).toFixed(d);

  // An arrow pointing up, centred on (0, 0), about 56 units long.
  const ARROW_PATH = 'M0,-28 L17,-5 L6,-5 L6,28 L-6,28 L-6,-5 L-17,-5 Z';
  const ROTATE = { up: 0, right: 90, down: 180, left: 270 };

  function buildGrid() {
    const { rows, cols, cells } = state.world;
    const svg = $('grid');
    svg.setAttribute('viewBox', `0 0 ${cols * CELL} ${rows * CELL}`);
    svg.style.aspectRatio = `${cols} / ${rows}`;
    svg.textContent = '';
    const defs = el('defs', {}, svg);
    const marker = el('marker', {
      id: 'head', viewBox: '0 0 10 10', refX: '5', refY: '5',
      markerWidth: '3', markerHeight: '3', orient: 'auto-start-reverse',
    }, defs);
    el('path', { d: 'M0,0 L10,5 L0,10 Z', class: 'move-head' }, marker);
    const cellsG = el('g', { id: 'cells' }, svg);
    const marks = el('g', { id: 'marks' }, svg);
    const policy = el('g', { id: 'policy' }, svg);
    cells.forEach((colour, s) => {
      const [r, c] = [Math.floor(s / cols), s % cols];
      const rect = el('rect', {
        id: `cell-${s}`, 'data-cell': s, class: `cell c${colour}`,
        x: c * CELL, y: r * CELL, width: CELL, height: CELL,
      }, cellsG);
      const title = el('title', {}, rect);
      title.textContent = `row ${r}, column ${c}: ${COLOUR_NAMES[colour]}`;
      rect.addEventListener('click', () => send({ kind: 'cell', cell: s }));
      el('rect', {
        class: 'room-mark', id: `mark-${s}`, x: c * CELL + 6, y: r * CELL + 6,
        width: CELL - 12, height: CELL - 12, stroke: ROOM_STROKE[colour], visibility: 'hidden',
      }, marks);
      const g = el('g', { id: `policy-${s}`, transform: `translate(${c * CELL + CELL / 2},${r * CELL + CELL / 2})` }, policy);
      el('path', { class: 'policy', d: ARROW_PATH, transform: 'scale(0.6)' }, g);
      const t = el('text', { class: 'value-text', 'text-anchor': 'middle', 'dominant-baseline': 'central', visibility: 'hidden' }, g);
      t.textContent = '';
    });
    el('g', { id: 'near' }, svg);
    el('g', { id: 'move' }, svg);
    const robot = el('g', { id: 'robot', visibility: 'hidden' }, svg);
    el('rect', { x: -30, y: -30, width: 60, height: 60, rx: 14, fill: '#263238', stroke: '#fff', 'stroke-width': 4 }, robot);
    el('circle', { cx: -12, cy: -6, r: 6, fill: '#fff' }, robot);
    el('circle', { cx: 12, cy: -6, r: 6, fill: '#fff' }, robot);
    el('rect', { x: -12, y: 10, width: 24, height: 5, rx: 2, fill: '#fff' }, robot);
    built = true;
  }

  // A colour for a value, from pale (low) to deep purple (high): a hue no room has.
  function heat(t) {
    const stops = [[242, 240, 247], [158, 154, 200], [84, 39, 143]];
    const x = Math.min(Math.max(t, 0), 1) * (stops.length - 1);
    const i = Math.min(Math.floor(x), stops.length - 2);
    const f = x - i;
    const c = stops[i].map((v, k) => Math.round(v + f * (stops[i + 1][k] - v)));
    return [`rgb(${c.join(',')})`, x > 1.1 ? '#ffffff' : '#1d2430'];
  }

  function drawGrid() {
    const { cells } = state.world;
    const lo = Math.min(...state.values);
    const hi = Math.max(...state.values);
    cells.forEach((colour, s) => {
      const rect = $(`cell-${s}`);
      const g = $(`policy-${s}`);
      const arrow = g.firstChild;
      const text = g.lastChild;
      const a = state.greedy[s];
      if (showValues) {
        const [fill, ink] = heat(hi > lo ? (state.values[s] - lo) / (hi - lo) : 0.5);
        rect.style.fill = fill;
        $(`mark-${s}`).setAttribute('visibility', colour === 0 ? 'hidden' : 'visible');
        arrow.setAttribute('visibility', 'hidden');
        text.setAttribute('visibility', 'visible');
        text.setAttribute('fill', ink);
        text.textContent = state.values[s].toFixed(2);
      } else {
        rect.style.fill = '';
        $(`mark-${s}`).setAttribute('visibility', 'hidden');
        text.setAttribute('visibility', 'hidden');
        arrow.setAttribute('visibility', 'visible');
        if (a === 'stay') {
          arrow.setAttribute('d', 'M0,-14 A14,14 0 1,0 0.01,-14 Z');
          arrow.setAttribute('transform', 'scale(0.6)');
        } else {
          arrow.setAttribute('d', ARROW_PATH);
          arrow.setAttribute('transform', `rotate(${ROTATE[a]}) scale(0.6)`);
        }
      }
      arrow.dataset.action = a;
    });
    const robot = $('robot');
    const move = $('move');
    const near = $('near');
    move.textContent = '';
    near.textContent = '';
    const at = state.at;
    if (!at) {
      robot.setAttribute('visibility', 'hidden');
      return;
    }
    const [x, y] = centre(at.state);
    robot.setAttribute('visibility', 'visible');
    robot.setAttribute('transform', `translate(${x},${y})`);
    robot.dataset.cell = at.state;
    robot.dataset.announced = at.announced;
    $(`policy-${at.state}`).firstChild.setAttribute('visibility', 'hidden');
    $(`policy-${at.state}`).lastChild.setAttribute('visibility', 'hidden');
    if (at.announced === 'stay') {
      el('circle', { class: 'move-stay', cx: x, cy: y, r: 42 }, move);
    } else {
      const [dr, dc] = DELTA[at.announced];
      el('line', {
        class: 'move-line', x1: x + dc * 34, y1: y + dr * 34, x2: x + dc * 78, y2: y + dr * 78,
        'marker-end': 'url(#head)',
      }, move);
    }
    // The cells a click can instruct, while the robot asks.
    if (state.phase === 'asking' && role === 'teacher') {
      const [r, c] = rowCol(at.state);
      for (const a of ['up', 'right', 'down', 'left']) {
        const [nr, nc] = [r + DELTA[a][0], c + DELTA[a][1]];
        if (nr < 0 || nc < 0 || nr >= state.world.rows || nc >= state.world.cols) continue;
        el('rect', { class: 'near', x: nc * CELL + 5, y: nr * CELL + 5, width: CELL - 10, height: CELL - 10, rx: 8 }, near);
      }
    }
  }

  function drawWeights() {
    const box = $('weights');
    if (!box.childElementCount) {
      COLOUR_NAMES.forEach((name, i) => {
        const n = document.createElement('span');
        n.className = 'name';
        n.textContent = name;
        const track = document.createElement('div');
        track.className = 'track';
        track.innerHTML = `<div class="zero"></div><div class="bar w${i}" id="bar-${i}"></div>`;
        const v = document.createElement('span');
        v.className = 'num';
        v.id = `w-${i}`;
        box.append(n, track, v);
      });
    }
    // Scaled to the largest weight: what matters to a teacher is which colours it prefers.
    const scale = Math.max(0.05, ...state.weights.map(Math.abs));
    state.weights.forEach((w, i) => {
      const bar = $(`bar-${i}`);
      const width = (Math.abs(w) / scale) * 50;
      bar.style.width = `${width}%`;
      bar.style.left = `${w < 0 ? 50 - width : 50}%`;
      const num = $(`w-${i}`);
      num.textContent = fmt(w, 3);
      num.dataset.value = String(w);
    });
  }

  function drawCounts() {
    const g = state.given;
    const t = state.total;
    $('n-instr-ep').textContent = g.instructions;
    $('n-score-ep').textContent = g.scores;
    $('n-none-ep').textContent = g.nothing;
    $('n-instr').textContent = t.instructions;
    $('n-score').textContent = t.scores;
    $('n-none').textContent = t.nothing;
  }

  function curve(svg, title, cls, key, top) {
    const W = 320;
    const H = 90;
    const L = 30;
    const B = 24;
    const T = 20;
    const R = 10;
    svg.setAttribute('viewBox', `0 0 ${W} ${H}`);
    svg.textContent = '';
    const hist = state.history;
    // A continued robot's episodes are numbered on from those it held.
    const first = state.run.first_episode;
    const n = Math.max(state.run.episodes, 2);
    const ymax = top === null ? Math.max(1, ...hist.map((h) => h[key])) : top;
    const X = (e) => L + ((e - first - 1) / (n - 1)) * (W - L - R);
    const Y = (v) => H - B - (v / ymax) * (H - B - T);
    const t = el('text', { class: 'title', x: L, y: 14 }, svg);
    t.textContent = title;
    el('line', { class: 'axis', x1: L, y1: H - B, x2: W - R, y2: H - B }, svg);
    el('line', { class: 'axis', x1: L, y1: T, x2: L, y2: H - B }, svg);
    for (const [v, y] of [[0, Y(0)], [ymax, Y(ymax)]]) {
      const l = el('text', { class: 'label', x: L - 4, y: y + 4, 'text-anchor': 'end' }, svg);
      l.textContent = v.toFixed(v === 0 ? 0 : 1);
    }
    for (const e of [first + 1, first + n]) {
      const l = el('text', { class: 'label', x: X(e), y: H - 8, 'text-anchor': 'middle' }, svg);
      l.textContent = e;
    }
    const xl = el('text', { class: 'label', x: (L + W - R) / 2, y: H - 8, 'text-anchor': 'middle' }, svg);
    xl.textContent = 'episode';
    if (hist.length > 1) {
      el('polyline', { class: `line ${cls}`, points: hist.map((h) => `${X(h.episode)},${Y(h[key])}`).join(' ') }, svg);
    }
    for (const h of hist) {
      const c = el('circle', { class: cls, cx: X(h.episode), cy: Y(h[key]), r: 3.5, 'data-episode': h.episode, 'data-value': String(h[key]) }, svg);
      const tt = el('title', {}, c);
      tt.textContent = `episode ${h.episode}: ${h[key].toFixed(2)}`;
    }
  }

  function drawMetrics() {
    const hist = state.history;
    if (hist.length) {
      const h = hist[hist.length - 1];
      $('metrics').textContent = `Episode ${h.episode} ${h.reached_goal ? 'reached the goal' : 'ended'} after ${h.steps} steps. ` +
        `Now it would reach the goal from ${(h.goal_success * 100).toFixed(0)}% of the cells, ` +
        `with ${h.violations.toFixed(2)} rule violations per cell.`;
    }
    curve($('curve-goal'), 'Goal success', 'goal', 'goal_success', 1);
    curve($('curve-viol'), 'Violations', 'viol', 'violations', null);
  }

  function drawText() {
    // A study's condition may take one kind of feedback only: the other's controls go.
    $('instruct-group').hidden = !!state.offered && !state.offered.instructions;
    $('score-group').hidden = !!state.offered && !state.offered.scores;
    const at = state.at;
    const run = state.run;
    const ep = at ? at.episode + 1 : run.first_episode + (state.history.length || 1);
    $('episode-count').textContent = `Episode ${ep} of ${run.first_episode + run.episodes}`;
    $('episode-count').dataset.episode = at ? at.episode : '';
    $('step-count').textContent = at ? `Step ${at.step + 1} of at most ${run.max_steps}` : 'Step –';
    $('step-count').dataset.step = at ? at.step : '';
    if (run.follow_instructions) {
      const note = $('instruct-note');
      if (!note.dataset.follow) {
        note.dataset.follow = 'yes';
        note.innerHTML = '<strong>It makes the move you instruct</strong> (this run follows instructions), and learns from it.';
      }
    }
    const q = $('question');
    if (state.phase === 'asking' && at) {
      const [r, c] = rowCol(at.state);
      q.innerHTML = `The robot at row ${r}, column ${c} will move <span class="move"></span>. What should it learn?`;
      q.querySelector('.move').textContent = `${ARROW[at.announced]} ${WORDS[at.announced]}`;
    } else if (state.phase === 'working') {
      q.textContent = 'The robot is learning and moving…';
    } else if (state.phase === 'finished') {
      q.textContent = 'The session is over.';
    } else {
      q.textContent = 'Waiting for the robot…';
    }
    $('status').textContent = role === 'teacher' ? 'You are teaching' : 'Watching only';
    const banner = $('banner');
    const take = $('take-over');
    banner.className = '';
    take.hidden = true;
    if (state.end) {
      banner.hidden = false;
      if (state.end.error) {
        banner.className = 'error';
        $('banner-text').textContent = `The session stopped: ${state.end.error}`;
      } else {
        banner.className = 'over';
        const log = run.log ? ` What was taught is in ${run.log}.` : '';
        $('banner-text').textContent = `The session is over after ${state.end.episodes} episodes.${log} You can close this page.`;
      }
    } else if (role === 'viewer') {
      banner.hidden = false;
      $('banner-text').textContent = teaching
        ? 'This page only watches: another page is teaching.'
        : 'Nobody is teaching: the teaching page was closed.';
      take.hidden = false;
    } else {
      banner.hidden = true;
    }
  }

  // Controls are greyed, not disabled, while the robot does not ask: a focused control keeps
  // its focus (Tab users keep their place), and a press is answered with the reason.
  function drawControls() {
    const live = role === 'teacher' && state.phase === 'asking';
    for (const b of document.querySelectorAll('#teach-panel button')) {
      b.setAttribute('aria-disabled', String(!live));
    }
    if (!live) disarmQuit();
  }

  let shownQuestion = null;
  let shownEpisode = null;

  function render() {
    if (!built) buildGrid();
    // A refusal was about the question it answered; a confirmation, about this episode.
    const q = state.question ? state.question.id : null;
    const ep = state.at ? state.at.episode : null;
    const m = $('message');
    if ((q !== shownQuestion && m.dataset.kind === 'refused') || ep !== shownEpisode) {
      m.textContent = '';
      m.dataset.kind = '';
    }
    shownQuestion = q;
    shownEpisode = ep;
    document.body.dataset.rev = state.rev;
    document.body.dataset.role = role;
    document.body.dataset.phase = state.phase;
    drawGrid();
    drawWeights();
    drawCounts();
    drawMetrics();
    drawText();
    drawControls();
  }

  function say(text, refused) {
    const m = $('message');
    m.textContent = text;
    m.dataset.kind = refused ? 'refused' : 'taken';
  }

  function describe(input) {
    switch (input.kind) {
      case 'instruct': return `Instructed ${WORDS[input.action]}`;
      case 'cell': return 'Instructed by a click';
      case 'score': return `Scored ${fmt(input.value, 0).replace('+0', '0').replace('−0', '0')}`;
      case 'nothing': return 'No feedback';
      case 'end_episode': return 'Episode ended: the robot finishes it on its own';
      case 'quit': return 'Session ended';
      default: return 'Answered';
    }
  }

  async function post(path, body) {
    return fetch(api(path), {
      method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body),
    });
  }

  // Every answer goes to the server, which takes it or says why not; once the session is over
  // there is nobody to take it (the server may have exited), so nothing is sent.
  async function send(input) {
    if (!state) return;
    if (state.phase === 'finished' || state.end) {
      say('Not sent: the session is over.', true);
      return;
    }
    const question = state.question ? state.question.id : 0;
    const episode = state.at ? state.at.episode : null;
    let r;
    try {
      r = await post('/api/answer', { client, question, input });
    } catch (e) {
      say('Not taken: no connection to host-sim.', true);
      return;
    }
    if (r.ok) {
      // Said only while the episode it was about is still on the page.
      if (state.at && state.at.episode === episode) say(`${describe(input)}.`, false);
      return;
    }
    let why = `the server answered ${r.status}`;
    try {
      why = (await r.json()).refused || why;
    } catch (e) { /* not JSON: keep the status */ }
    say(`Not taken: ${why}.`, true);
  }

  function disarmQuit() {
    quitArmed = false;
    $('quit').classList.remove('armed');
  }

  function quit() {
    if (!quitArmed) {
      quitArmed = true;
      $('quit').classList.add('armed');
      say('Press Q (or End session) again to end the session.', false);
      return;
    }
    disarmQuit();
    send({ kind: 'quit' });
  }

  function toggleValues(on) {
    showValues = on;
    $('values-toggle').checked = on;
    $('heat-legend').hidden = !on;
    if (state) drawGrid();
  }

  function wire() {
    // After a click (not a keyboard press) the control gives the focus back, so that Enter
    // means "no feedback" again rather than "the button clicked last".
    document.addEventListener('click', (e) => {
      const c = e.target instanceof Element && e.target.closest('button, input, label');
      if (c && e.detail > 0) setTimeout(() => document.activeElement && document.activeElement.blur(), 0);
    });
    for (const b of document.querySelectorAll('[data-action]')) {
      b.addEventListener('click', () => send({ kind: 'instruct', action: b.dataset.action }));
    }
    for (const b of document.querySelectorAll('[data-score]')) {
      b.addEventListener('click', () => send({ kind: 'score', value: Number(b.dataset.score) }));
    }
    $('nothing').addEventListener('click', () => send({ kind: 'nothing' }));
    $('end-episode').addEventListener('click', () => send({ kind: 'end_episode' }));
    $('quit').addEventListener('click', quit);
    $('values-toggle').addEventListener('change', (e) => toggleValues(e.target.checked));
    $('take-over').addEventListener('click', async () => {
      if (state && (state.phase === 'finished' || state.end)) return;
      await post('/api/take', { client });
    });
    document.addEventListener('keydown', (e) => {
      if (e.ctrlKey || e.metaKey || e.altKey) return;
      const t = e.target;
      // Enter and Space on a focused control press that control.
      if ((e.key === 'Enter' || e.key === ' ') && t instanceof Element && t.closest('button, input, label')) return;
      const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
      if (key !== 'q') disarmQuit();
      if (KEYS[key]) send({ kind: 'instruct', action: KEYS[key] });
      else if (key in SCORE_KEYS) send({ kind: 'score', value: SCORE_KEYS[key] });
      else if (key === 'Enter') send({ kind: 'nothing' });
      else if (key === 'e') send({ kind: 'end_episode' });
      else if (key === 'q') quit();
      else if (key === 'v') toggleValues(!showValues);
      else return;
      e.preventDefault();
    });
  }

  function connect() {
    source = new EventSource(`${api('/api/events')}&load=${load}`);
    source.onmessage = (e) => {
      const m = JSON.parse(e.data);
      role = m.role;
      teaching = m.teaching;
      state = m.state;
      // A study shows another page now (a questionnaire, the next block): load it.
      if (state.interlude) {
        source.close();
        location.reload();
        return;
      }
      render();
      if (state.phase === 'finished') source.close();
    };
    source.onerror = () => {
      if (state && state.phase === 'finished') return;
      $('status').textContent = 'No connection to host-sim: trying again…';
      document.body.dataset.role = '';
    };
  }

  // Closing or reloading: the server forgets this page's stream at once, so that another
  // page can teach (a reload comes back with the same id and goes on teaching).
  window.addEventListener('pagehide', () => {
    if (source) source.close();
    fetch(api('/api/leave'), {
      method: 'POST',
      keepalive: true,
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ client, load }),
    }).catch(() => {});
  });

  wire();
  connect();
})();
