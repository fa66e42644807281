// vrdemo viz serve's page: every episode of a dataset version in a sortable table of quality
// scores; the chosen episode's plots and a 3D replay (MuJoCo geoms drawn with the record page's
// makeGeom) scrubbed by frame; flags with a reason; a new version without the flagged episodes.
// API: vrdemo/dataset/serve.py. Every call carries the session token of the page's URL.
import * as THREE from 'three';
import { makeGeom } from './app.js';

const token = new URLSearchParams(location.search).get('token') || '';
const COLUMNS = [
  ['rank', 'rank', (v) => v], ['episode', 'episode', (v) => v], ['duration_s', 'duration', (v) => `${v.toFixed(2)} s`],
  ['idle_share', 'idle', (v) => `${Math.round(100 * v)}%`], ['idle_lead_s', 'lead-in', (v) => `${v.toFixed(2)} s`],
  ['idle_tail_s', 'tail', (v) => `${v.toFixed(2)} s`], ['flicker_per_s', 'flicker', (v) => `${v.toFixed(2)}/s`],
  ['held_decisions', 'held', (v) => v], ['untracked_frames', 'untracked', (v) => v], ['path_length', 'path', (v) => v.toPrecision(3)],
  ['activation_distance', 'zone', (v) => `${(100 * v).toFixed(1)} cm`], ['replay_success', 'replay', (v) => (v ? 'ok' : 'fail')],
  ['live_success', 'live', (v) => (v ? 'ok' : 'fail')],
  ['intervention_share', 'operator', (v) => `${Math.round(100 * v)}%`], ['intervention_where', 'where (# operator)', (v) => v],
  ['flag', 'flag', (v) => v], ['reasons', 'reasons', (v) => v.join('; ')],
];

async function api(path, body) {
  const options = { headers: { 'X-Vrdemo-Token': token } };
  if (body !== undefined) Object.assign(options, { method: 'POST', body: JSON.stringify(body), headers: { ...options.headers, 'Content-Type': 'application/json' } });
  const response = await fetch(path, options);
  if (!response.ok) throw new Error(`${response.status}: ${(await response.text()).trim()}`);
  return response.json();
}

async function apiVideo(path) {
  const response = await fetch(path, { headers: { 'X-Vrdemo-Token': token } });
  if (!response.ok) throw new Error(`${response.status}: ${(await response.text()).trim()}`);
  return URL.createObjectURL(await response.blob());
}

class Replay {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x2a2f36);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x334455, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(1, 2, 1.5);
    this.scene.add(sun);
    this.world = new THREE.Group();
    this.world.rotation.x = -Math.PI / 2; // MuJoCo's z up -> three's y up
    this.scene.add(this.world);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 20);
    this.geoms = [];
    this.poses = [];
    this.frame = 0;
  }

  load(data) {
    for (const g of this.geoms) this.world.remove(g);
    this.geoms = data.geoms.map((spec) => { const g = makeGeom(spec); this.world.add(g); return g; });
    this.poses = data.poses;
    // aim at what moves: the geoms' centre in the first frame, planes (the floor) left out
    const centre = new THREE.Vector3();
    let n = 0;
    data.geoms.forEach((spec, i) => { if (spec.type !== 'plane') { const p = data.poses[0][i]; centre.add(new THREE.Vector3(p[0], p[2], -p[1])); n += 1; } });
    centre.divideScalar(Math.max(n, 1));
    this.camera.position.copy(centre).add(new THREE.Vector3(0.35, 0.25, 0.45));
    this.camera.lookAt(centre);
    this.show(0);
  }

  show(frame) {
    this.frame = Math.max(0, Math.min(frame, this.poses.length - 1));
    const poses = this.poses[this.frame] || [];
    poses.forEach((p, i) => {
      const g = this.geoms[i];
      g.position.set(p[0], p[1], p[2]);
      g.quaternion.set(p[4], p[5], p[6], p[3]);
    });
    this.draw();
  }

  draw() {
    const { clientWidth: w, clientHeight: h } = this.canvas;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / Math.max(h, 1);
    this.camera.updateProjectionMatrix();
    this.renderer.render(this.scene, this.camera);
  }
}

function text(id, value, error = false) {
  const el = document.getElementById(id);
  el.textContent = value;
  el.classList.toggle('error', error);
}

async function main(state) {
  const info = await api('/api/dataset');
  state.info = info;
  state.rows = info.episodes;
  const replay = new Replay(document.getElementById('view'));
  const slider = document.getElementById('frame');
  const head = document.getElementById('columns');
  const shown = COLUMNS.filter(([key]) => key === 'flag' || state.rows.some((r) => r[key] !== null && r[key] !== undefined));
  for (const [key, label] of shown) {
    const th = document.createElement('th');
    th.textContent = label;
    th.dataset.key = key;
    if (key === 'reasons') th.className = 'reasons';
    th.onclick = () => { state.sort = [key, state.sort[0] === key && state.sort[1] === 'asc' ? 'desc' : 'asc']; render(); };
    head.appendChild(th);
  }

  function summary() {
    const flagged = state.rows.filter((r) => r.flag).length;
    text('summary', `${info.path}: ${state.rows.length} episodes, ${state.rows.filter((r) => r.reasons.length).length} outliers, ${flagged} flagged (flags in ${info.flags_file})`);
    document.getElementById('make-version').disabled = flagged === 0;
  }

  function render() {
    const [key, dir] = state.sort;
    const value = (r) => (key === 'reasons' ? r.reasons.length : r[key]);
    const rows = [...state.rows].sort((a, b) => {
      const x = value(a); const y = value(b);
      if (x === y) return a.episode - b.episode;
      if (x === null || x === undefined) return 1;
      if (y === null || y === undefined) return -1;
      return (x < y ? -1 : 1) * (dir === 'asc' ? 1 : -1);
    });
    for (const th of head.children) th.dataset.dir = th.dataset.key === key ? dir : '';
    const body = document.getElementById('rows');
    body.replaceChildren(...rows.map((r) => {
      const tr = document.createElement('tr');
      tr.dataset.episode = r.episode;
      tr.classList.toggle('outlier', r.reasons.length > 0);
      tr.classList.toggle('flagged', Boolean(r.flag));
      tr.classList.toggle('selected', r.episode === state.selected);
      for (const [k, , fmt] of shown) {
        const td = document.createElement('td');
        const v = r[k];
        td.textContent = v === null || v === undefined ? '–' : fmt(v);
        if (k === 'reasons' || k === 'flag') td.className = k;
        tr.appendChild(td);
      }
      tr.onclick = () => select(r.episode);
      return tr;
    }));
    summary();
  }

  async function select(episode) {
    state.selected = episode;
    state.replay = null;
    render();
    const row = state.rows.find((r) => r.episode === episode);
    text('episode-title', `episode ${episode}${row.reasons.length ? ': ' + row.reasons.join('; ') : ''}`);
    document.getElementById('reason').value = row.flag || '';
    for (const id of ['flag', 'unflag']) document.getElementById(id).disabled = false;
    const plots = api(`/api/episodes/${episode}/plots`).then((data) => {
      if (state.selected !== episode) return;
      document.getElementById('plots').replaceChildren(...data.plots.map((p) => {
        const img = document.createElement('img');
        img.src = p.src;
        img.alt = p.title;
        return img;
      }));
    });
    // the dataset's camera videos (observation.images.<name>), each the episode's part as an MP4
    const cameras = Promise.all((info.cameras || []).map(async (camera) => {
      const figure = document.createElement('figure');
      const video = document.createElement('video');
      Object.assign(video, { controls: true, muted: true, loop: true, width: 256 });
      video.dataset.camera = camera;
      const caption = document.createElement('figcaption');
      caption.textContent = `camera ${camera}`;
      figure.append(video, caption);
      video.src = await apiVideo(`/api/episodes/${episode}/video/${encodeURIComponent(camera)}`);
      return figure;
    })).then((figures) => {
      if (state.selected === episode) document.getElementById('cameras').replaceChildren(...figures);
    });
    if (info.replay) {
      const data = await api(`/api/episodes/${episode}/replay`);
      if (state.selected !== episode) return;
      replay.load(data);
      state.replay = data;
      slider.max = data.poses.length - 1;
      slider.value = 0;
      slider.disabled = false;
      document.getElementById('play').disabled = false;
      showFrame(0);
    }
    await Promise.all([plots, cameras]);
  }

  function showFrame(k) {
    replay.show(k);
    state.frame = replay.frame;
    slider.value = replay.frame;
    text('frame-label', `frame ${replay.frame} / ${replay.poses.length - 1} (${(replay.frame / info.fps).toFixed(2)} s)`);
  }
  state.showFrame = showFrame;
  state.select = select;
  slider.oninput = () => showFrame(Number(slider.value));
  // ← → step a frame (Shift: ten) while an episode's replay is shown and no text field has the keys
  document.addEventListener('keydown', (event) => {
    if (!state.replay || event.target.tagName === 'INPUT' && event.target.type === 'text') return;
    const step = { ArrowRight: 1, ArrowLeft: -1 }[event.key];
    if (step) { showFrame(replay.frame + step * (event.shiftKey ? 10 : 1)); event.preventDefault(); }
  });
  document.getElementById('play').onclick = () => {
    if (state.playing) { clearInterval(state.playing); state.playing = null; return; }
    state.playing = setInterval(() => {
      if (replay.frame >= replay.poses.length - 1) { clearInterval(state.playing); state.playing = null; return; }
      showFrame(replay.frame + 1);
    }, 1000 / info.fps);
  };

  async function setFlag(reason) {
    try {
      const data = await api('/api/flags', { episode: state.selected, reason });
      for (const r of state.rows) r.flag = data.flags[String(r.episode)] ? data.flags[String(r.episode)].reason : null;
      text('result', reason ? `flagged episode ${state.selected}` : `unflagged episode ${state.selected}`);
    } catch (error) {
      text('result', String(error.message), true);
    }
    render();
  }
  document.getElementById('flag').onclick = () => setFlag(document.getElementById('reason').value || 'flagged');
  document.getElementById('unflag').onclick = () => setFlag('');
  document.getElementById('make-version').onclick = async () => {
    try {
      const data = await api('/api/filter', {});
      state.lastVersion = data;
      text('result', `${data.reused ? 'found existing' : 'wrote'} ${data.path} (${data.kept.length} episodes; also: ${data.command})`);
    } catch (error) {
      text('result', String(error.message), true);
    }
  };
  render();
  window.addEventListener('resize', () => replay.draw());
}

// window.vizdemo: the page's state, for a person at the console and for the browser test
const state = { rows: [], sort: ['rank', 'asc'], selected: null, replay: null, playing: null, lastVersion: null, loaded: false };
window.vizdemo = state;
state.ready = main(state).then(() => { state.loaded = true; }, (error) => { document.getElementById('summary').textContent = String(error); });
