// The study's pages: the start page (a participant code), the participant's pages between
// teaching blocks (consent, questionnaires, thanks) and the experimenter's page. The teaching
// itself is the pendant's page, which the server serves at / while a block is taught.
(() => {
  'use strict';
  const $ = (id) => document.getElementById(id);
  const token = new URLSearchParams(location.search).get('token') || '';
  const api = (path) => `${path}?token=${encodeURIComponent(token)}`;
  const page = document.body.dataset.page;
  let info = null;
  let shownKey = null;

  function say(text, refused) {
    $('message').textContent = text;
    $('message').dataset.kind = refused ? 'refused' : 'taken';
  }

  function show(id) {
    for (const s of ['start', 'consent', 'questionnaire', 'done', 'experimenter']) {
      $(s).hidden = s !== id;
    }
  }

  async function post(path, body) {
    let r;
    try {
      r = await fetch(api(path), {
        method: 'POST',
        headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify(body),
      });
    } catch (e) {
      say('Not sent: no connection to the study server.', true);
      return null;
    }
    let v = null;
    try { v = await r.json(); } catch (e) { /* not JSON */ }
    if (!r.ok) {
      say(`Not taken: ${(v && v.refused) || `the server answered ${r.status}`}.`, true);
      return null;
    }
    return v || {};
  }

  function buildItems(items) {
    const form = $('items');
    form.textContent = '';
    for (const item of items) {
      const fs = document.createElement('fieldset');
      fs.dataset.id = item.id;
      fs.dataset.kind = item.kind;
      const legend = document.createElement('legend');
      legend.textContent = item.text;
      fs.append(legend);
      if (item.kind === 'likert') {
        const min = item.min ?? 1;
        const max = item.max ?? 7;
        const scale = document.createElement('div');
        scale.className = 'scale';
        if (item.low) scale.append(`${item.low} `);
        for (let v = min; v <= max; v++) {
          const label = document.createElement('label');
          const input = document.createElement('input');
          input.type = 'radio';
          input.name = item.id;
          input.setAttribute('value', String(v));
          label.append(input, ` ${v}`);
          scale.append(label);
        }
        if (item.high) scale.append(` ${item.high}`);
        fs.append(scale);
      } else {
        const t = document.createElement('textarea');
        t.name = item.id;
        t.maxLength = item.max_chars ?? 2000;
        fs.append(t);
      }
      form.append(fs);
    }
  }

  function answers() {
    const out = {};
    for (const fs of $('items').querySelectorAll('fieldset')) {
      const id = fs.dataset.id;
      if (fs.dataset.kind === 'likert') {
        const c = fs.querySelector('input:checked');
        if (c) out[id] = Number(c.value);
      } else {
        const t = fs.querySelector('textarea').value;
        if (t !== '') out[id] = t;
      }
    }
    return out;
  }

  function renderParticipant() {
    const st = info.status.stage;
    document.body.dataset.stage = st.stage;
    $('status').textContent = `Participant ${info.code}` + (info.status.paused ? ' · paused by the experimenter' : '');
    if (st.stage === 'teaching') {
      // The server serves the teaching page now.
      location.reload();
      return;
    }
    if (st.stage === 'consent') {
      show('consent');
      $('consent-welcome').textContent = info.texts.welcome;
      $('consent-text').textContent = info.texts.consent;
      $('instructions').textContent = info.texts.instructions;
    } else if (st.stage === 'episode' || st.stage === 'end') {
      const key = st.stage === 'end' ? 'end' : `${st.block}/${st.episode}`;
      // Which questionnaire this is (block/episode from 0, or "end"), for the tests.
      document.body.dataset.at = key;
      show('questionnaire');
      if (key !== shownKey) {
        shownKey = key;
        $('questionnaire-title').textContent = st.stage === 'end'
          ? 'Last questions'
          : `Questions about episode ${st.episode + 1} of ${info.episodes}`;
        buildItems(info.items);
      }
    } else {
      show('done');
      $('thanks').textContent = info.status.ended ? 'The session is over. Thank you.' : (info.texts.thanks || 'Thank you.');
    }
  }

  function renderExperimenter() {
    show('experimenter');
    $('status').textContent = `${info.participants.length} participants · conditions: ${info.conditions.join(', ')}`;
    const body = document.querySelector('#participants tbody');
    body.textContent = '';
    for (const p of info.participants) {
      const tr = document.createElement('tr');
      tr.dataset.code = p.code;
      const st = p.stage;
      const stage = st.stage === 'teaching' ? `teaching block ${st.block + 1}, episode ${st.episode + 1}`
        : st.stage === 'episode' ? `questionnaire after block ${st.block + 1}, episode ${st.episode + 1}`
          : st.stage;
      const cells = [p.code, p.number + 1, p.blocks.join(' → '),
        stage + (p.paused ? ' (paused)' : '') + (p.ended ? ' (ended)' : '') + (p.error ? ` (error: ${p.error})` : ''),
        p.answers, p.last_think_ms ?? '–', p.median_think_ms ?? '–', p.questionnaires,
        p.last_answers.map(([k, v]) => `${k}: ${v}`).join('; ')];
      for (const c of cells) {
        const td = document.createElement('td');
        td.textContent = String(c);
        tr.append(td);
      }
      const td = document.createElement('td');
      for (const action of [p.paused ? 'resume' : 'pause', 'end']) {
        const b = document.createElement('button');
        b.type = 'button';
        b.textContent = action;
        b.dataset.action = action;
        b.disabled = p.ended || st.stage === 'done';
        b.addEventListener('click', async () => {
          if (await post('/api/control', { participant: p.code, action })) say(`${p.code}: ${action}.`, false);
          refresh();
        });
        td.append(b);
      }
      tr.append(td);
      body.append(tr);
    }
  }

  async function refresh() {
    const path = page === 'experimenter' ? '/api/participants' : '/api/study';
    try {
      const r = await fetch(api(path));
      if (!r.ok) { $('status').textContent = `The server answered ${r.status}.`; return; }
      info = await r.json();
    } catch (e) {
      $('status').textContent = 'No connection to the study server: trying again…';
      return;
    }
    $('title').textContent = info.title;
    if (page === 'start') {
      show('start');
      $('welcome').textContent = info.texts.welcome;
      $('status').textContent = '';
    } else if (page === 'experimenter') renderExperimenter();
    else renderParticipant();
  }

  $('join-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    const v = await post('/api/join', { code: $('code').value.trim() });
    if (v && v.token) location.href = `/?token=${encodeURIComponent(v.token)}`;
  });
  $('agree').addEventListener('click', async () => {
    if (await post('/api/consent', { participant: info.code })) refresh();
  });
  $('submit-answers').addEventListener('click', async () => {
    const st = info.status.stage;
    const body = { participant: info.code, answers: answers() };
    if (st.stage === 'episode') { body.block = st.block; body.episode = st.episode; }
    if (await post('/api/questionnaire', body)) { say('Thank you: the answers are saved.', false); refresh(); }
  });

  refresh();
  if (page !== 'start') setInterval(refresh, 700);
})();
