// vrdemo record's page: streams WebXR input to the server, draws the MuJoCo scene it sends back.
//
// Hand stage: the driving hand's 25 WebXR joints go out every XR frame; the robot hand is
// placed at that hand when an episode starts, the operator's own hands are drawn as ghosts,
// and the other hand's pinch starts / discards / moves on. Lift stage: the driving
// controller's grip pose, buttons, trigger and thumbstick go out; its B/Y button (or the
// other controller's trigger) is the episode control. Protocol: vrdemo/record/server.py.
import * as THREE from 'three';

const SEND_BUFFER_LIMIT = 64 * 1024; // bytes waiting in the socket: beyond it a frame is skipped, not queued
const PINCH_ON = 0.015; // m between thumb and index tips
const PINCH_OFF = 0.03;
const INLINE_ANCHOR = new THREE.Vector3(0, 1.1, -0.45);
const BUTTONS = { trigger: 0, grip: 1, stick: 3, primary: 4, secondary: 5 }; // xr-standard gamepad mapping

function round(v, digits) {
  const f = 10 ** digits;
  return Math.round(v * f) / f;
}

// The session token comes in the page's own URL (the one `vrdemo record` prints); the server
// refuses the WebSocket without it, and any page that is not its own.
class Link {
  constructor(token, onMessage, onClose) {
    const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
    const query = token ? `?token=${encodeURIComponent(token)}` : '';
    this.ws = new WebSocket(`${scheme}://${location.host}/ws${query}`);
    this.ws.onmessage = (event) => onMessage(JSON.parse(event.data));
    this.ws.onclose = onClose;
    this.opened = new Promise((resolve) => { this.ws.onopen = resolve; });
    this.skipped = 0;
    this.sent = 0;
  }

  send(message) {
    if (this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify(message));
  }

  sendFrame(message) {
    if (this.ws.readyState !== WebSocket.OPEN) return;
    if (this.ws.bufferedAmount > SEND_BUFFER_LIMIT) { this.skipped += 1; return; }
    this.ws.send(JSON.stringify(message));
    this.sent += 1;
  }
}

// The MuJoCo world (z up) inside the XR world (y up), placed so that `anchor` lands on a point.
class RobotScene {
  constructor(parent) {
    this.world = new THREE.Group();
    parent.add(this.world);
    this.geoms = [];
    this.anchor = new THREE.Vector3();
    this.rotation = new THREE.Quaternion();
  }

  build(message) {
    for (const g of this.geoms) this.world.remove(g);
    this.geoms = message.geoms.map((spec) => {
      const geom = makeGeom(spec);
      this.world.add(geom);
      return geom;
    });
    const m = message.xr_from_robot;
    const basis = new THREE.Matrix4().set(m[0][0], m[0][1], m[0][2], 0, m[1][0], m[1][1], m[1][2], 0, m[2][0], m[2][1], m[2][2], 0, 0, 0, 0, 1);
    this.rotation.setFromRotationMatrix(basis);
    this.world.quaternion.copy(this.rotation);
    this.anchor.fromArray(message.anchor);
    this.placeAt(INLINE_ANCHOR);
  }

  placeAt(point) {
    const anchorInXr = this.anchor.clone().applyQuaternion(this.rotation);
    this.world.position.copy(point).sub(anchorInXr);
  }

  pose(poses) {
    poses.forEach((p, i) => {
      const g = this.geoms[i];
      if (!g) return;
      g.position.set(p[0], p[1], p[2]);
      g.quaternion.set(p[4], p[5], p[6], p[3]);
    });
  }
}

export function makeGeom(spec) {
  const [a, b, c] = spec.size;
  let geometry;
  let alongZ = false;
  if (spec.type === 'box') geometry = new THREE.BoxGeometry(2 * a, 2 * b, 2 * c);
  else if (spec.type === 'sphere') geometry = new THREE.SphereGeometry(a, 24, 16);
  else if (spec.type === 'ellipsoid') geometry = new THREE.SphereGeometry(1, 24, 16).scale(a, b, c);
  else if (spec.type === 'cylinder') { geometry = new THREE.CylinderGeometry(a, a, 2 * b, 28); alongZ = true; }
  else if (spec.type === 'capsule') { geometry = new THREE.CapsuleGeometry(a, 2 * b, 6, 16); alongZ = true; }
  else geometry = new THREE.PlaneGeometry(a > 0 ? 2 * a : 3, b > 0 ? 2 * b : 3);
  const [r, g, bl, alpha] = spec.rgba;
  const material = new THREE.MeshStandardMaterial({ color: new THREE.Color(r, g, bl), roughness: 0.6, metalness: 0.1,
    transparent: alpha < 1, opacity: alpha, side: spec.type === 'plane' ? THREE.DoubleSide : THREE.FrontSide });
  const mesh = new THREE.Mesh(geometry, material);
  if (alongZ) mesh.rotation.x = Math.PI / 2; // three's cylinders run along y, MuJoCo's along z
  const holder = new THREE.Group();
  holder.name = spec.name || spec.body;
  holder.add(mesh);
  return holder;
}

// The operator's own hand, as translucent joint spheres.
class GhostHand {
  constructor(parent, color) {
    const material = new THREE.MeshStandardMaterial({ color, transparent: true, opacity: 0.45 });
    this.mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 10, 8), material, 25);
    this.mesh.visible = false;
    this.mesh.frustumCulled = false;
    parent.add(this.mesh);
    this.m = new THREE.Matrix4();
  }

  update(poses, radii) {
    for (let j = 0; j < 25; j += 1) {
      this.m.fromArray(poses, 16 * j);
      const r = Math.max(radii[j], 0.004);
      this.m.scale(new THREE.Vector3(r, r, r));
      this.mesh.setMatrixAt(j, this.m);
    }
    this.mesh.instanceMatrix.needsUpdate = true;
    this.mesh.visible = true;
  }
}

// A status board floating over the scene (the DOM panel is not visible in the headset).
class Board {
  constructor(parent) {
    this.canvas = document.createElement('canvas');
    this.canvas.width = 512;
    this.canvas.height = 128;
    this.texture = new THREE.CanvasTexture(this.canvas);
    this.mesh = new THREE.Mesh(new THREE.PlaneGeometry(0.32, 0.08), new THREE.MeshBasicMaterial({ map: this.texture, transparent: true }));
    parent.add(this.mesh);
  }

  show(title, line, color, progress) {
    const ctx = this.canvas.getContext('2d');
    ctx.clearRect(0, 0, 512, 128);
    ctx.fillStyle = 'rgba(20,24,28,0.8)';
    ctx.fillRect(0, 0, 512, 128);
    ctx.fillStyle = color;
    ctx.font = 'bold 44px sans-serif';
    ctx.fillText(title, 18, 52);
    ctx.fillStyle = '#dde';
    ctx.font = '26px sans-serif';
    ctx.fillText(line, 18, 92);
    ctx.fillStyle = '#3a7bd5';
    ctx.fillRect(18, 106, 476 * progress, 10);
    this.texture.needsUpdate = true;
  }
}

export function start({ emulated = false } = {}) {
  const params = new URLSearchParams(location.search);
  const el = (id) => document.getElementById(id);
  const canvas = el('view');
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: params.has('emulate') });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  renderer.setSize(window.innerWidth, window.innerHeight, false);
  renderer.xr.enabled = true;
  renderer.xr.setReferenceSpaceType('local');
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x2a2f36);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x445566, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.4);
  sun.position.set(0.6, 2.5, 1.2);
  scene.add(sun);
  const camera = new THREE.PerspectiveCamera(50, window.innerWidth / window.innerHeight, 0.02, 20);
  camera.position.set(0.32, 1.32, -0.08);
  camera.lookAt(INLINE_ANCHOR);
  const robot = new RobotScene(scene);
  const ghosts = { left: new GhostHand(scene, 0x66ccff), right: new GhostHand(scene, 0xffcc66) };
  const board = new Board(scene);
  const controllerMarker = new THREE.Mesh(new THREE.BoxGeometry(0.03, 0.03, 0.08), new THREE.MeshStandardMaterial({ color: 0xffcc66, transparent: true, opacity: 0.6 }));
  controllerMarker.visible = false;
  scene.add(controllerMarker);

  const api = {
    stage: null, role: null, scene: null, state: null, notices: [], framesSent: 0, xr: false, emulated,
    control: (action) => link.send({ type: 'control', action }),
    enterVR: () => enterVR(),
  };
  let resolveReady;
  api.ready = new Promise((resolve) => { resolveReady = resolve; });
  window.vrdemo = api;

  let drivingHand = 'right';
  let anchoredForEpisode = null;
  const poseBuffer = new Float32Array(16 * 25);
  const radiiBuffer = new Float32Array(25);
  const lastJoints = {};
  const pinching = { left: false, right: false };
  const pressed = {};
  const palm = new THREE.Vector3();

  const token = params.get('token');
  const link = new Link(token, onMessage, () => {
    el('status').textContent = api.role ? 'disconnected from the server' : 'the server refused this page';
    // a refused handshake says nothing to a page; these are the two reasons a served page is refused
    if (!api.role) {
      el('help').textContent = token
        ? 'Open the exact URL `vrdemo record` printed: another address for this computer is another origin (or start it with --allow-origin), and a restarted server has a new token.'
        : 'This address has no ?token=...: open the URL `vrdemo record` printed, token included.';
    }
  });
  link.opened.then(() => link.send({ type: 'hello', stage: params.get('stage') || undefined, role: params.get('role') || 'operator', device: navigator.userAgent }));

  function onMessage(msg) {
    if (msg.type === 'welcome') {
      api.stage = msg.stage;
      api.role = msg.role;
      drivingHand = msg.hand;
      el('stage').textContent = `· ${msg.stage} stage · ${msg.role}`;
      el('help').textContent = msg.stage === 'hand'
        ? `Put your ${msg.hand} hand where the robot hand is and pinch with your other hand to start. Close your hand on the object; the robot follows your fingers. Pinch again to discard a running episode, or to move on after the result.`
        : `Hold the ${msg.hand} controller: move it to move the hand, thumbstick for pitch/yaw, A/X to grasp. B/Y (or the other controller's trigger) starts, discards and moves on.`;
    } else if (msg.type === 'scene') {
      api.scene = msg;
      robot.build(msg);
      anchoredForEpisode = null;
      el('episode').textContent = `scene ${msg.index}: ${describeScene(msg)}`;
      resolveReady(api);
    } else if (msg.type === 'state') {
      api.state = msg;
      robot.pose(msg.poses);
      showState(msg);
    } else if (msg.type === 'notice') {
      api.notices.push(msg);
      const line = document.createElement('div');
      line.textContent = msg.message;
      el('notices').prepend(line);
    }
  }

  function describeScene(msg) {
    const s = msg.scene;
    return msg.stage === 'hand' ? `${s.kind}, ${Math.round(s.mass * 1000)} g` : `${s.task} grasp of a ${Math.round(2 * s.half_length * 100)} cm cylinder`;
  }

  function showState(msg) {
    const words = { ready: 'Ready', success: 'Success', fail: 'Failed' };
    const title = words[msg.status] || msg.status;
    const status = el('status');
    status.textContent = title;
    status.className = msg.status === 'success' || msg.status === 'fail' ? msg.status : '';
    el('progress').value = msg.progress;
    const toggle = el('toggle');
    toggle.textContent = { idle: 'Start', recording: 'Discard', done: 'Next' }[msg.state];
    for (const id of ['toggle', 'retry', 'next']) el(id).disabled = api.role !== 'operator';
    const driving = msg.control ? ` · ${msg.control === 'operator' ? 'YOU drive' : 'the policy drives'}` : '';
    const hint = { idle: 'pinch / B to start', recording: `decision ${msg.decision}${driving}`, done: `${msg.saved} saved · pinch / B: next` }[msg.state];
    el('status').dataset.control = msg.control || '';
    const color = { success: '#7ee787', fail: '#ff7b72' }[msg.status] || '#ffffff';
    board.show(title, hint, color, msg.progress);
  }

  el('toggle').onclick = () => api.control('toggle');
  el('retry').onclick = () => api.control('retry');
  el('next').onclick = () => api.control('next');
  window.addEventListener('keydown', (e) => {
    if (e.key === 't') { api.takeover = true; return; } // held: the operator takes control from a policy
    const action = { ' ': 'toggle', s: 'start', d: 'discard', n: 'next', r: 'retry' }[e.key];
    if (action) api.control(action);
  });
  window.addEventListener('keyup', (e) => { if (e.key === 't') api.takeover = false; });

  async function enterVR() {
    const session = await navigator.xr.requestSession('immersive-vr', { optionalFeatures: ['hand-tracking', 'local-floor'] });
    await renderer.xr.setSession(session);
    api.xr = true;
    session.addEventListener('end', () => { api.xr = false; });
    return session;
  }

  if (navigator.xr) {
    navigator.xr.isSessionSupported('immersive-vr').then((ok) => {
      el('enter').disabled = !ok;
      if (!ok) el('help').textContent += ' (This browser has no immersive VR: open the page in the Quest Browser.)';
    });
    el('enter').onclick = () => enterVR().catch((err) => { el('status').textContent = `VR failed: ${err.message}`; });
  } else {
    el('help').textContent = 'No WebXR here: open this page in the Quest Browser (see docs/record.md).';
  }

  function sendHand(frame, source, ref, time) {
    const joints = Array.from(source.hand.values());
    const valid = frame.fillPoses(joints, ref, poseBuffer);
    if (valid) frame.fillJointRadii(joints, radiiBuffer);
    const side = source.handedness;
    if (valid) ghosts[side].update(poseBuffer, radiiBuffer);
    if (side !== drivingHand) {
      if (valid) detectPinch(side);
      return;
    }
    if (valid) {
      const m = new THREE.Matrix4();
      const p = new THREE.Vector3();
      const q = new THREE.Quaternion();
      const s = new THREE.Vector3();
      lastJoints.value = joints.map((_, j) => {
        m.fromArray(poseBuffer, 16 * j).decompose(p, q, s);
        return [round(p.x, 5), round(p.y, 5), round(p.z, 5), round(q.x, 5), round(q.y, 5), round(q.z, 5), round(q.w, 5)];
      });
      lastJoints.radii = Array.from(radiiBuffer, (r) => round(r, 4));
      // the palm's centre: halfway from the wrist (joint 0) to the middle finger's knuckle (joint 11)
      palm.set(poseBuffer[12] + poseBuffer[16 * 11 + 12], poseBuffer[13] + poseBuffer[16 * 11 + 13], poseBuffer[14] + poseBuffer[16 * 11 + 14]).multiplyScalar(0.5);
      placeRobot(palm);
    }
    if (!lastJoints.value) return; // nothing tracked yet
    link.sendFrame({ type: 'frame', t: round(time / 1000, 6), joints: lastJoints.value, radii: lastJoints.radii, tracked: valid, ...(api.takeover ? { takeover: true } : {}) });
    api.framesSent = link.sent;
  }

  function detectPinch(side) {
    const tip = (j) => new THREE.Vector3(poseBuffer[16 * j + 12], poseBuffer[16 * j + 13], poseBuffer[16 * j + 14]);
    const gap = tip(4).distanceTo(tip(9)); // thumb-tip, index-finger-tip
    if (!pinching[side] && gap < PINCH_ON) { pinching[side] = true; api.control('toggle'); }
    else if (pinching[side] && gap > PINCH_OFF) pinching[side] = false;
  }

  function sendController(frame, source, ref, time) {
    if (!source.gripSpace || !source.gamepad) return;
    const pose = frame.getPose(source.gripSpace, ref);
    const gp = source.gamepad;
    const down = (i) => Boolean(gp.buttons[i] && gp.buttons[i].pressed);
    const side = source.handedness;
    if (side !== drivingHand) {
      edge(`${side}-trigger`, down(BUTTONS.trigger));
      return;
    }
    if (!pose) return;
    const { position: p, orientation: o } = pose.transform;
    controllerMarker.position.set(p.x, p.y, p.z);
    controllerMarker.quaternion.set(o.x, o.y, o.z, o.w);
    controllerMarker.visible = true;
    placeRobot(new THREE.Vector3(p.x, p.y, p.z));
    const buttons = Object.fromEntries(Object.entries(BUTTONS).map(([name, i]) => [name, down(i)]));
    edge(`${side}-secondary`, buttons.secondary);
    // A Quest flags a controller pose it only estimates (tracking lost); iwer flags every emulated pose.
    const tracked = emulated || !pose.emulatedPosition;
    link.sendFrame({
      type: 'frame', t: round(time / 1000, 6), tracked,
      pose: [p.x, p.y, p.z, o.x, o.y, o.z, o.w].map((v) => round(v, 5)),
      buttons, trigger: round(gp.buttons[0]?.value ?? 0, 3), grip: round(gp.buttons[1]?.value ?? 0, 3),
      thumbstick: [round(gp.axes[2] ?? 0, 3), round(-(gp.axes[3] ?? 0), 3)], // WebXR's stick y points down
    });
    api.framesSent = link.sent;
  }

  function edge(key, isDown) {
    if (isDown && !pressed[key]) api.control('toggle');
    pressed[key] = isDown;
  }

  // Idle: the robot follows the operator's hand so they can line up; an episode freezes it where it started.
  function placeRobot(point) {
    const state = api.state && api.state.state;
    if (state === 'recording') {
      if (anchoredForEpisode !== api.state.episode) { robot.placeAt(point); anchoredForEpisode = api.state.episode; }
      return;
    }
    if (state === 'idle') robot.placeAt(point);
  }

  function placeBoard() {
    const above = robot.anchor.clone().add(new THREE.Vector3(0.05, 0, 0.22)).applyQuaternion(robot.rotation).add(robot.world.position);
    board.mesh.position.copy(above);
    const eye = renderer.xr.isPresenting ? renderer.xr.getCamera().position : camera.position;
    board.mesh.lookAt(eye);
  }

  renderer.setAnimationLoop((time, frame) => {
    if (frame && api.role === 'operator') {
      const ref = renderer.xr.getReferenceSpace();
      for (const source of frame.session.inputSources) {
        if (source.hand && api.stage === 'hand') sendHand(frame, source, ref, time);
        else if (!source.hand && api.stage === 'lift') sendController(frame, source, ref, time);
      }
    }
    placeBoard();
    renderer.render(scene, camera);
  });

  window.addEventListener('resize', () => {
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.updateProjectionMatrix();
    renderer.setSize(window.innerWidth, window.innerHeight, false);
  });
  return api;
}
