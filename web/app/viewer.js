// The 3D view: an omomo GLB (skinned body + the moving object, y up,
// metres; layout in motion-format's glb module) on a floor grid, played by
// an AnimationMixer, with an orbit camera and optional hand-contact
// markers. Only three.js and the canvas here; the controls are player.js.
//
// Rendering is on demand (a change of time, camera, size or markers), so
// a paused view costs nothing. After each render the canvas carries
// `data-frame` (the frame it shows), which lets tests and tools wait for a
// given frame to be on screen.

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

/** Joint nodes that carry the contact markers (joints24 names). */
const PALMS = { left: 'left_palm', right: 'right_palm' };
const MARKER_RADIUS_M = 0.045;

/**
 * A floor grid of `size` metres with lines every `step` metres (darker on
 * whole metres), at y = 0. Each line is cut into cell-long segments: a
 * single long line that passes behind the camera is dropped whole by some
 * software renderers (SwiftShader), a short segment only loses itself.
 */
function floorGrid(size, step) {
  const half = size / 2;
  const cells = Math.round(size / step);
  const positions = [];
  const colors = [];
  const minor = new THREE.Color(0xc4c9d1);
  const major = new THREE.Color(0x9aa1ab);
  for (let i = 0; i <= cells; i++) {
    const a = -half + i * step;
    const color = Math.abs(a - Math.round(a)) < 1e-6 ? major : minor;
    for (let j = 0; j < cells; j++) {
      const b0 = -half + j * step;
      const b1 = b0 + step;
      positions.push(a, 0, b0, a, 0, b1, b0, 0, a, b1, 0, a);
      for (let k = 0; k < 4; k++) colors.push(color.r, color.g, color.b);
    }
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.Float32BufferAttribute(positions, 3));
  geometry.setAttribute('color', new THREE.Float32BufferAttribute(colors, 3));
  const grid = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ vertexColors: true }));
  grid.name = 'floor_grid';
  return grid;
}

export class Viewer {
  /**
   * Draws into a new canvas inside `container`. `onTime(frame)` is called
   * whenever the shown frame changes (playing or not). Throws when the
   * browser has no WebGL.
   */
  constructor(container, { onTime = () => {} } = {}) {
    this.container = container;
    this.onTime = onTime;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.canvas = this.renderer.domElement;
    this.canvas.setAttribute('data-testid', 'viewer-canvas');
    container.append(this.canvas);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xeef0f3);
    this.scene.fog = new THREE.Fog(0xeef0f3, 12, 30);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 2.0);
    sun.position.set(3, 6, 4);
    this.scene.add(sun);
    this.grid = floorGrid(24, 0.5);
    this.scene.add(this.grid);

    this.camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
    this.camera.position.set(3, 2, 4);
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.target.set(0, 0.9, 0);
    this.controls.enableDamping = true;
    this.controls.addEventListener('change', () => this.invalidate());

    this.model = null;
    this.mixer = null;
    this.duration = 0;
    this.fps = 30;
    this.frameCount = 0;
    this.time = 0;
    this.speed = 1;
    this.playing = false;
    this.contacts = null;
    this.showContacts = true;
    this.markers = {};
    this.dirty = true;
    this.lastTick = performance.now();

    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
    this.resize();
    this.renderer.setAnimationLoop((now) => this.tick(now));
  }

  /**
   * Shows the GLB in `buffer` (an ArrayBuffer), replacing the current
   * model. `contacts` is `{left, right}` (one 0/1 per frame) or null.
   * Resolves to `{frames, fps, duration}`.
   */
  async load(buffer, { contacts = null } = {}) {
    const gltf = await new GLTFLoader().parseAsync(buffer, '');
    this.unload();
    const clip = gltf.animations[0];
    if (!clip) throw new Error('the GLB file has no animation');
    this.model = gltf.scene;
    // A skinned body's bounds are those of its bind pose; once the person
    // walks away from it, culling by them would hide the body.
    this.model.traverse((node) => {
      if (node.isSkinnedMesh) node.frustumCulled = false;
    });
    this.scene.add(this.model);
    this.fps = Number(gltf.asset?.extras?.omomo?.fps) || 30;
    this.duration = clip.duration;
    this.frameCount = Math.round(clip.duration * this.fps) + 1;
    this.mixer = new THREE.AnimationMixer(this.model);
    this.mixer.clipAction(clip).play();
    this.contacts = contacts;
    this.markers = {};
    for (const [side, name] of Object.entries(PALMS)) {
      const joint = this.model.getObjectByName(name);
      if (!joint) continue;
      const marker = new THREE.Mesh(
        new THREE.SphereGeometry(MARKER_RADIUS_M, 20, 12),
        new THREE.MeshStandardMaterial({ color: 0x18a058, emissive: 0x0c6b3a, roughness: 0.4 }),
      );
      marker.name = `${side}_contact_marker`;
      marker.visible = false;
      joint.add(marker);
      this.markers[side] = marker;
    }
    this.frameCamera();
    this.setTime(0);
    return { frames: this.frameCount, fps: this.fps, duration: this.duration };
  }

  /** Removes the model and frees its GPU memory. */
  unload() {
    if (!this.model) return;
    this.scene.remove(this.model);
    this.model.traverse((node) => {
      node.geometry?.dispose();
      const materials = Array.isArray(node.material) ? node.material : [node.material];
      for (const material of materials) material?.dispose();
    });
    this.model = null;
    this.mixer = null;
    this.frameCount = 0;
    this.invalidate();
  }

  /** Aims the camera at where the motion happens, from the front-right. */
  frameCamera() {
    const box = new THREE.Box3();
    const samples = 24;
    const point = new THREE.Vector3();
    for (let i = 0; i <= samples; i++) {
      this.mixer.setTime((this.duration * i) / samples);
      this.model.updateMatrixWorld(true);
      for (const name of ['pelvis', 'head', 'left_foot', 'right_foot']) {
        const joint = this.model.getObjectByName(name);
        if (joint) box.expandByPoint(joint.getWorldPosition(point));
      }
      const object = this.model.children.find((c) => c.isMesh && !c.isSkinnedMesh);
      if (object) box.expandByPoint(object.getWorldPosition(point));
    }
    if (box.isEmpty()) return;
    const center = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const reach = Math.max(size.x, size.z, size.y, 1.8);
    center.y = Math.max(center.y, 0.9);
    this.controls.target.copy(center);
    const direction = new THREE.Vector3(0.55, 0.35, 1).normalize();
    const distance = (1.1 * reach) / (2 * Math.tan(THREE.MathUtils.degToRad(this.camera.fov / 2))) + 0.5;
    this.camera.position.copy(center).addScaledVector(direction, distance);
    // The floor grid (0.5 m squares) follows the motion, on whole metres.
    this.grid.position.set(Math.round(center.x), 0, Math.round(center.z));
    this.scene.fog.near = distance * 2;
    this.scene.fog.far = distance * 2 + 25;
    this.camera.near = Math.max(distance / 200, 0.01);
    this.camera.far = distance * 50;
    this.camera.updateProjectionMatrix();
    this.home = { target: center.clone(), position: this.camera.position.clone() };
    this.controls.update();
  }

  /** Back to the framing chosen at load. */
  resetCamera() {
    if (!this.home) return;
    this.controls.target.copy(this.home.target);
    this.camera.position.copy(this.home.position);
    this.controls.update();
    this.invalidate();
  }

  /** The frame shown now. */
  get frame() {
    return Math.min(Math.round(this.time * this.fps), Math.max(this.frameCount - 1, 0));
  }

  setTime(seconds) {
    this.time = Math.min(Math.max(seconds, 0), this.duration);
    this.mixer?.setTime(this.time);
    this.updateMarkers();
    this.invalidate();
    this.onTime(this.frame);
  }

  setFrame(frame) {
    this.setTime(frame / this.fps);
  }

  play() {
    if (!this.mixer) return;
    if (this.time >= this.duration) this.setTime(0);
    this.playing = true;
    this.lastTick = performance.now();
  }

  pause() {
    this.playing = false;
  }

  setSpeed(speed) {
    this.speed = speed;
  }

  setShowContacts(show) {
    this.showContacts = show;
    this.updateMarkers();
    this.invalidate();
  }

  updateMarkers() {
    const frame = this.frame;
    for (const [side, marker] of Object.entries(this.markers)) {
      marker.visible = Boolean(this.showContacts && this.contacts?.[side]?.[frame]);
    }
  }

  invalidate() {
    this.dirty = true;
  }

  resize() {
    const width = Math.max(this.container.clientWidth, 1);
    const height = Math.max(this.container.clientHeight, 1);
    this.renderer.setSize(width, height, false);
    this.camera.aspect = width / height;
    this.camera.updateProjectionMatrix();
    this.invalidate();
  }

  tick(now) {
    const dt = Math.min((now - this.lastTick) / 1000, 0.25);
    this.lastTick = now;
    if (this.playing && this.mixer) {
      let t = this.time + dt * this.speed;
      if (t > this.duration) t = this.duration > 0 ? t % this.duration : 0;
      this.setTime(t);
    }
    // Damping keeps the camera moving for a moment after a drag.
    this.controls.update();
    if (!this.dirty) return;
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.canvas.dataset.frame = this.model ? String(this.frame) : '';
  }
}
