// End to end in real headless Chromium: `scores serve` on the shared PSB chairs (real part
// meshes), parts picked by clicking in the 3D view, a composition, the result checked in the
// canvas and its download read by `scores info`. Screenshots of each step and the timings go to
// tests/e2e/out/. Needs: target/release/scores (cargo build --release), the shared data, and
// Chromium (`apt-get install chromium`; $CHROMIUM names another binary).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, execFileSync } from 'node:child_process';
import { mkdtempSync, mkdirSync, writeFileSync, existsSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import puppeteer from 'puppeteer-core';

const here = dirname(fileURLToPath(import.meta.url));
const repo = resolve(here, '../..');
const bin = join(repo, 'target/release/scores');
const shared = process.env.SCORES_DATA ?? resolve(repo, '../shared/data');
const out = join(here, 'out');
const port = 18000 + (process.pid % 1000);
const url = `http://127.0.0.1:${port}/`;
let server;
let browser;
const timings = {};

before(async () => {
  assert.ok(existsSync(bin), `${bin} is missing: run cargo build --release first`);
  assert.ok(existsSync(join(shared, 'psb')), `${shared}/psb is missing: the test needs the shared data`);
  mkdirSync(out, { recursive: true });
  const data = join(mkdtempSync(join(tmpdir(), 'scores-e2e-')), 'psb');
  execFileSync(bin, ['import', 'psb', join(shared, 'psb'), '-o', data]);
  server = spawn(bin, ['serve', '--data', data, '--split', 'all', '--addr', `127.0.0.1:${port}`], { stdio: 'inherit' });
  for (let i = 0; i < 100; i++) {
    try { if ((await fetch(url + 'api/shapes')).ok) break; } catch { /* not up yet */ }
    await new Promise(r => setTimeout(r, 100));
  }
  browser = await puppeteer.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    headless: true,
    // Software GL: SwiftShader (the renderer is recorded in timings.json). Not
    // `--use-angle=swiftshader`, which puts the same SwiftShader behind a second start of the
    // GPU path that costs the first WebGL context about 0.6 s.
    args: ['--no-sandbox', '--enable-unsafe-swiftshader', '--window-size=1300,1000'],
  });
});

after(async () => {
  await browser?.close();
  server?.kill();
  writeFileSync(join(out, 'timings.json'), JSON.stringify(timings, null, 2) + '\n');
});

/// After the page's next animation frame, where views draw what they were asked to.
async function nextFrame(page) {
  await page.evaluate(() => new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done))));
}

/// Share of a canvas's pixels that are not the white background.
async function drawn(page, selector) {
  await nextFrame(page);
  return page.$eval(selector, c => {
    const img = new Image();
    return new Promise(done => {
      img.onload = () => {
        const t = document.createElement('canvas');
        t.width = c.width; t.height = c.height;
        const g = t.getContext('2d');
        g.drawImage(img, 0, 0);
        const d = g.getImageData(0, 0, t.width, t.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0 && (d[i] < 240 || d[i + 1] < 240 || d[i + 2] < 240)) n++;
        done(n / (d.length / 4));
      };
      img.src = c.toDataURL('image/png');
    });
  });
}

test('pick parts in 3D, compose, and read the download back', async () => {
  const page = await browser.newPage();
  await page.setViewport({ width: 1300, height: 1000 });
  const t0 = Date.now();
  await page.goto(url);
  await page.waitForFunction('window.scoresReady === true', { timeout: 20000 });
  // Navigation start to the page's ready flag, as the page measures it; the wall time here
  // adds puppeteer's own start in the new page.
  timings.page_ready_ms = await page.evaluate(() => window.scoresReadyMs);
  timings.page_ready_wall_ms = Date.now() - t0;
  await page.waitForFunction('window.scoresShownMs !== undefined', { timeout: 20000 });
  timings.page_shown_ms = await page.evaluate(() => window.scoresShownMs);
  // Where the time to ready goes: the page's marks and when its requests finished.
  timings.page_steps_ms = await page.evaluate(() => {
    const steps = {};
    for (const m of performance.getEntriesByType('mark')) steps[m.name] = Math.round(m.startTime);
    for (const r of performance.getEntriesByType('resource')) {
      const name = new URL(r.name).pathname;
      if (!(name in steps)) steps[name] = Math.round(r.responseEnd);
    }
    const nav = performance.getEntriesByType('navigation')[0];
    steps.html = Math.round(nav.responseEnd);
    steps.dom_content_loaded = Math.round(nav.domContentLoadedEventEnd);
    return steps;
  });
  timings.webgl_renderer = await page.evaluate(() => {
    const gl = window.scoresViewers.A.renderer.getContext();
    return gl.getParameter(gl.getExtension('WEBGL_debug_renderer_info').UNMASKED_RENDERER_WEBGL);
  });
  assert.match(timings.webgl_renderer, /SwiftShader/, 'software GL');
  await page.screenshot({ path: join(out, '1-loaded.png') });
  // PSB chairs face every which way: the server auto-orients B when the page loads.
  const loadTurn = await page.evaluate(() => window.scoresOrientedB?.turn);
  assert.ok([0, 90, 180, 270].includes(loadTurn), `B auto-oriented at load (${loadTurn})`);
  assert.equal(+(await page.$eval('#rot', i => i.value)), loadTurn);
  timings.auto_orient_at_load_degrees = loadTurn;
  assert.ok((await drawn(page, '#srcA canvas')) > 0.05, 'source A shows its mesh');
  assert.ok((await drawn(page, '#srcB canvas')) > 0.05, 'source B shows its mesh');

  // Click the middle of A's view: the part under the cursor toggles, and its tick with it.
  const ticked = () => page.$$eval('#srcA .parts input', cs => cs.map(c => c.checked));
  const before = await ticked();
  const box = await (await page.$('#srcA canvas')).boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.up();
  const afterClick = await ticked();
  assert.equal(afterClick.filter((c, i) => c !== before[i]).length, 1, 'one part toggled by the click');
  // Click it again: back as it was (so A keeps its default upper parts).
  await page.mouse.down();
  await page.mouse.up();
  assert.deepEqual(await ticked(), before);
  // Orbit by dragging: the view changes, and the linked views turn with it.
  await nextFrame(page);
  const still = await page.$eval('#srcA canvas', c => c.toDataURL());
  const direction = name => page.evaluate(n => {
    const v = window.scoresViewers[n];
    return v.camera.position.clone().sub(v.controls.target).normalize().toArray();
  }, name);
  const bBefore = await direction('B');
  await page.mouse.move(box.x + 60, box.y + 60);
  await page.mouse.down();
  await page.mouse.move(box.x + 160, box.y + 90, { steps: 8 });
  await page.mouse.up();
  await nextFrame(page);
  assert.notEqual(await page.$eval('#srcA canvas', c => c.toDataURL()), still, 'dragging orbits the view');
  const [aDir, bDir, rDir] = [await direction('A'), await direction('B'), await direction('result')];
  const near = (u, v) => u.every((x, i) => Math.abs(x - v[i]) < 1e-6);
  assert.ok(!near(bDir, bBefore), 'the linked view B turned');
  assert.ok(near(aDir, bDir) && near(aDir, rDir), `linked views look the same way (${aDir} ${bDir} ${rDir})`);
  await page.screenshot({ path: join(out, '2-picked.png') });

  // The gizmo on B follows the page's ready flag.
  await page.waitForFunction('window.scoresGizmoMs !== undefined', { timeout: 20000 });
  timings.gizmo_ready_ms = await page.evaluate(() => window.scoresGizmoMs);
  // The result view shows the assembly; drag one of B's parts to place B roughly.
  assert.ok((await drawn(page, '#res canvas')) > 0.03, 'the assembly shows');
  const at = await page.evaluate(() => {
    const v = window.scoresViewers.result;
    const r = v.canvas.getBoundingClientRect();
    // Probe a grid for a pixel whose part is one of B's (numbered from 10000 in the preview),
    // away from the gizmo's handles.
    for (let y = 0.1; y < 0.95; y += 0.02) for (let x = 0.1; x < 0.95; x += 0.02) {
      const e = { clientX: r.left + x * r.width, clientY: r.top + y * r.height };
      const p = v.partAt(e);
      if (p !== null && p >= 10000 && window.scoresGizmoAxisAt(e.clientX, e.clientY) === null) return [e.clientX, e.clientY];
    }
    return null;
  });
  assert.ok(at, 'a part of B is visible in the assembly');
  assert.equal(await page.$eval('#off', i => i.value), '0,0,0');
  await page.mouse.move(at[0], at[1]);
  await page.mouse.down();
  await page.mouse.move(at[0] + 40, at[1] - 10, { steps: 6 });
  await page.mouse.up();
  const offset = (await page.$eval('#off', i => i.value)).split(',').map(Number);
  assert.equal(offset.length, 3);
  assert.ok(Math.hypot(...offset) > 0.01, `dragging B sets its offset (${offset})`);
  timings.dragged_offset = offset;
  await page.screenshot({ path: join(out, '2b-placed.png') });

  // The gizmo on B: a mouse drag on a handle of each mode changes what that mode places.
  const handleAt = axis => page.evaluate(a => {
    const r = window.scoresViewers.result.canvas.getBoundingClientRect();
    for (let y = 0.02; y < 0.98; y += 0.01) for (let x = 0.02; x < 0.98; x += 0.01) {
      const [cx, cy] = [r.left + x * r.width, r.top + y * r.height];
      if (window.scoresGizmoAxisAt(cx, cy) === a) return [cx, cy];
    }
    return null;
  }, axis);
  const gizmoDrag = async (button, axis, by) => {
    await page.click(button);
    const h = await handleAt(axis);
    assert.ok(h, `the gizmo's ${axis} handle shows in ${button}`);
    await page.mouse.move(h[0], h[1]);
    await page.mouse.down();
    await page.mouse.move(h[0] + by[0], h[1] + by[1], { steps: 8 });
    await page.mouse.up();
  };
  const fields = () => page.evaluate(() => ({ off: document.getElementById('off').value.split(',').map(Number),
    rot: +document.getElementById('rot').value, scl: +document.getElementById('scl').value }));
  const f0 = await fields();
  await gizmoDrag('#gMove', 'Y', [0, -30]);
  const f1 = await fields();
  assert.ok(f1.off[1] > f0.off[1] + 0.01 && f1.off[0] === f0.off[0] && f1.off[2] === f0.off[2], `the Y arrow moves B up only (${f0.off} -> ${f1.off})`);
  await gizmoDrag('#gTurn', 'Y', [40, 25]);
  const f2 = await fields();
  assert.ok(f2.rot !== f1.rot && f2.scl === f1.scl, `the up ring turns B (${f1.rot} -> ${f2.rot} degrees)`);
  await gizmoDrag('#gScale', 'Y', [0, -40]);
  const f3 = await fields();
  assert.ok(f3.scl > 1.02 && f3.rot === f2.rot, `a scale handle scales B uniformly (${f2.scl} -> ${f3.scl})`);
  timings.gizmo = { offset: f3.off, turn: f3.rot, scale: f3.scl };
  await page.screenshot({ path: join(out, '2c-gizmo.png') });
  // Back to B as it was dragged, so the composition below is the one measured before.
  await page.evaluate(o => {
    document.getElementById('off').value = o.offset.join(',');
    document.getElementById('rot').value = String(o.turn);
    document.getElementById('scl').value = '1';
    document.getElementById('off').dispatchEvent(new Event('change'));
  }, { offset, turn: loadTurn });
  await page.click('#gMove');

  const t1 = Date.now();
  await page.click('#go');
  await page.waitForFunction('window.scoresComposed !== undefined', { timeout: 30000 });
  timings.compose_round_trip_wall_ms = Date.now() - t1;
  timings.compose_round_trip_ms = await page.evaluate(() => window.scoresComposeMs);
  // The iterations arrive streamed while the composition runs, then the result.
  await page.waitForFunction('window.scoresLastResult !== undefined', { timeout: 30000 });
  const iterations = await page.evaluate(() => window.scoresLastResult.iterations);
  const r0 = await page.evaluate(() => window.scoresLastResult);
  // Of the round trip, the composition itself on the server.
  timings.compose_server_ms = r0.seconds * 1000;
  timings.compose_iterations = iterations;
  assert.equal(await page.evaluate(() => window.scoresStreamedFrames), iterations, 'every iteration was streamed');
  const frames = await page.$eval('#frame', s => +s.max);
  assert.equal(frames, iterations, 'one slider frame per iteration');
  // Moved parts are outlined in the last frame.
  const moved = await page.evaluate(() => window.scoresLastResult.moved.length);
  const outlines = await page.evaluate(() => window.scoresViewers.result.outlines.length);
  assert.ok(moved === 0 ? outlines === 0 : outlines >= moved, `moved parts outlined (${outlines} for ${moved})`);
  // The result is drawn with the sources' part meshes, not boxes (they follow the result).
  await page.waitForFunction(m => window.scoresResultMeshes === m, { timeout: 30000 }, r0.mesh);
  timings.result_view_triangles = await page.evaluate(() => window.scoresViewers.result.meshes.reduce((n, m) => n + m.geometry.index.count / 3, 0));
  assert.ok(timings.result_view_triangles > 12 * r0.output_parts * 10, `meshes in the result view (${timings.result_view_triangles} triangles)`);
  timings.moved_parts = moved;
  assert.ok((await drawn(page, '#energy')) > 0.01, 'the energy curve is drawn');
  // Removed parts stay in the last frame as ghosts.
  const last = await page.evaluate(async () => { const f = await (await fetch(window.scoresLastResult.history)).json(); return f[f.length - 1]; });
  assert.ok((last.ghosts ?? []).length >= (await page.evaluate(() => window.scoresLastResult.removed)), 'removed parts are ghosted');
  timings.removed_parts = await page.evaluate(() => window.scoresLastResult.removed);
  const r = await page.evaluate(() => window.scoresLastResult);
  assert.ok(r.output_parts >= 2);
  assert.ok((await drawn(page, '#res canvas')) > 0.03, 'the result shows');
  await page.screenshot({ path: join(out, '3-composed.png'), fullPage: true });

  // The download is a shape file every command reads.
  const json = await (await fetch(new URL(r.shape, url))).text();
  const file = join(out, 'composed.json');
  writeFileSync(file, json);
  const info = execFileSync(bin, ['info', file]).toString();
  assert.match(info, /parts\s+\d+/);

  // The GLB download is a valid binary glTF carrying the sources' part meshes (far more
  // triangles than the result's boxes would have).
  const glb = Buffer.from(await (await fetch(new URL(r.glb, url))).arrayBuffer());
  writeFileSync(join(out, 'composed.glb'), glb);
  assert.equal(glb.toString('latin1', 0, 4), 'glTF');
  assert.equal(glb.readUInt32LE(4), 2, 'glTF version 2');
  assert.equal(glb.readUInt32LE(8), glb.length, 'the header gives the file length');
  const jsonLength = glb.readUInt32LE(12);
  assert.equal(glb.toString('latin1', 16, 20), 'JSON');
  const gltf = JSON.parse(glb.toString('utf8', 20, 20 + jsonLength));
  const triangles = gltf.meshes.flatMap(m => m.primitives).reduce((n, p) => n + gltf.accessors[p.indices].count / 3, 0);
  timings.result_glb_triangles = triangles;
  assert.ok(gltf.meshes.length >= r.output_parts, 'a mesh per part');
  // The `gltf` crate (through `scores import glb`) reads it back: our extras rebuild the shape.
  const reimported = join(mkdtempSync(join(tmpdir(), 'scores-e2e-glb-')), 'glb');
  const imported = execFileSync(bin, ['import', 'glb', join(out, 'composed.glb'), '-o', reimported]).toString();
  assert.match(imported, /rebuilt exactly/, imported);
  assert.ok(triangles > 12 * gltf.meshes.length * 10, `part meshes, not boxes (${triangles} triangles)`);

  // Auto-orient turns B to one of four turns; a second composition, then Undo brings back the
  // first one's settings and result.
  await page.click('#orient');
  await page.waitForFunction("document.getElementById('status').textContent.includes('turned')", { timeout: 20000 });
  const turn = +(await page.$eval('#rot', i => i.value));
  assert.ok([0, 90, 180, 270].includes(turn), `auto-orient picked ${turn}`);
  timings.auto_orient_degrees = turn;
  const first = await page.evaluate(() => window.scoresLastResult.shape);
  await page.$eval('#eta', i => { i.value = '1'; });
  await page.click('#go');
  await page.waitForFunction(f => window.scoresLastResult.shape !== f, { timeout: 30000 }, first);
  assert.equal(await page.$eval('#undo', b => b.disabled), false, 'undo is offered');
  await page.click('#undo');
  await page.waitForFunction(f => window.scoresLastResult.shape === f, { timeout: 30000 }, first);
  assert.equal(await page.$eval('#eta', i => i.value), '0.7', 'undo restores the settings');
  assert.equal(+(await page.$eval('#rot', i => i.value)), loadTurn, 'undo restores B turn');
  await page.screenshot({ path: join(out, '4-undone.png'), fullPage: true });

  // Orbiting speed on the meshed source view (software GL).
  timings.orbit_fps = await page.evaluate(() => {
    const v = window.scoresViewers.A;
    const t = performance.now();
    // Turn the camera about the vertical axis through the target, one draw per step.
    const c = v.controls.target, p = v.camera.position;
    for (let i = 0; i < 60; i++) {
      const [dx, dz] = [p.x - c.x, p.z - c.z], a = 0.05;
      p.x = c.x + dx * Math.cos(a) - dz * Math.sin(a);
      p.z = c.z + dx * Math.sin(a) + dz * Math.cos(a);
      v.controls.update();
      v.drawNow();
      // Reading a pixel waits for the frame to be drawn (finish() alone may not).
      const gl = v.renderer.getContext();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
    }
    return 60000 / (performance.now() - t);
  });
  timings.triangles_source_a = await page.evaluate(() => window.scoresViewers.A.meshes.reduce((n, m) => n + m.geometry.index.count / 3, 0));
  // A 100k-triangle scene of PSB part meshes in the result view: the two sources' meshes
  // side by side, repeated until there are 100k triangles; orbit it.
  const big = await page.evaluate(() => {
    const parts = [];
    let triangles = 0, k = 0;
    const meshes = [...window.scoresViewers.A.meshes, ...window.scoresViewers.B.meshes];
    while (triangles < 100000) {
      for (const m of meshes) {
        const pos = m.geometry.attributes.position.array;
        parts.push({ part: parts.length, color: '#8899aa', positions: Array.from(pos, (x, i) => i % 3 === 0 ? x + 1.2 * k : x),
          triangles: Array.from(m.geometry.index.array) });
        triangles += m.geometry.index.count / 3;
      }
      k++;
    }
    const v = window.scoresViewers.result;
    v.show({ parts });
    // As a drag does: the controls start (the coarse copy is drawn while moving), then end.
    v.controls.dispatchEvent({ type: 'start' });
    const moving = v.meshes.reduce((n, m) => n + m.geometry.index.count / 3, 0);
    const drawnA = () => window.scoresViewers.A.meshes.reduce((n, m) => n + m.geometry.index.count / 3, 0);
    // The linked views follow with coarse copies too.
    const followerMoving = drawnA();
    const t = performance.now();
    const c = v.controls.target, p = v.camera.position;
    for (let i = 0; i < 60; i++) {
      const [dx, dz] = [p.x - c.x, p.z - c.z], a = 0.05;
      p.x = c.x + dx * Math.cos(a) - dz * Math.sin(a);
      p.z = c.z + dx * Math.sin(a) + dz * Math.cos(a);
      v.controls.update();
      v.drawNow();
      // Reading a pixel waits for the frame to be drawn (finish() alone may not).
      const gl = v.renderer.getContext();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
    }
    const fps = 60000 / (performance.now() - t);
    // The same with the linked source views drawn every frame too (they follow the camera).
    const t2 = performance.now();
    for (let i = 0; i < 30; i++) {
      const [dx, dz] = [p.x - c.x, p.z - c.z], a = 0.05;
      p.x = c.x + dx * Math.cos(a) - dz * Math.sin(a);
      p.z = c.z + dx * Math.sin(a) + dz * Math.cos(a);
      v.controls.update();
      for (const w of [v, window.scoresViewers.A, window.scoresViewers.B]) {
        w.drawNow();
        const gl = w.renderer.getContext();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
      }
    }
    const linkedFps = 30000 / (performance.now() - t2);
    v.controls.dispatchEvent({ type: 'end' });
    const still = v.meshes.reduce((n, m) => n + m.geometry.index.count / 3, 0);
    return { triangles, moving, still, fps, linkedFps, followerMoving, followerStill: drawnA() };
  });
  timings.orbit_100k_triangles = big.triangles;
  timings.orbit_100k_fps = big.fps;
  timings.orbit_100k_with_linked_views_fps = big.linkedFps;
  timings.orbit_100k_triangles_drawn_while_moving = big.moving;
  assert.ok(big.triangles >= 100000);
  assert.equal(big.still, big.triangles, 'full detail when the camera stops');
  assert.ok(big.moving < big.triangles, 'a coarser copy while it moves');
  assert.ok(big.followerMoving < big.followerStill, `a linked view follows with a coarser copy (${big.followerMoving} of ${big.followerStill} triangles)`);
  timings.linked_view_triangles_while_following = [big.followerMoving, big.followerStill];
  // Frame rates are reported (timings.json), not asserted: they depend on the machine.
  console.log(`orbit: ${timings.orbit_fps.toFixed(1)} fps on ${timings.triangles_source_a} triangles, ` +
    `${big.fps.toFixed(1)} fps on ${big.triangles} triangles`);
  await page.screenshot({ path: join(out, '5-100k-triangles.png'), fullPage: true });
  // What the coarse copy looks like (drawn while the camera moves).
  await page.evaluate(() => window.scoresViewers.result.controls.dispatchEvent({ type: 'start' }));
  await page.screenshot({ path: join(out, '6-100k-while-moving.png'), fullPage: true });
  await page.evaluate(() => window.scoresViewers.result.controls.dispatchEvent({ type: 'end' }));

  // The gallery: a picture per shape, the shown one marked; clicking another shows that shape.
  await page.waitForFunction(() => { const i = document.querySelector('#srcB .gallery img.on'); return i && i.complete && i.naturalWidth > 0; }, { timeout: 20000 });
  const gallery = await page.$$eval('#srcB .gallery img', is => is.map(i => i.dataset.id));
  assert.ok(gallery.length >= 2, 'the gallery lists the shapes');
  const shown = await page.$eval('#srcB select', s => s.value);
  assert.equal(await page.$eval('#srcB .gallery img.on', i => i.dataset.id), shown);
  const other = gallery.find(id => id !== shown);
  await page.click(`#srcB .gallery img[data-id="${other}"]`);
  await page.waitForFunction(id => document.querySelector('#srcB .gallery img.on')?.dataset.id === id, { timeout: 20000 }, other);
  assert.equal(await page.$eval('#srcB select', s => s.value), other, 'the gallery click picks the shape');
  // The new B is auto-oriented too.
  await page.waitForFunction(id => window.scoresOrientedB?.b === id, { timeout: 20000 }, other);
  // A new source is a new assembly: the old result's summary and downloads leave the page.
  assert.match(await page.$eval('#summary', d => d.textContent), /Compose to see/);
  assert.equal(await page.$eval('#result', d => d.innerHTML), '');
  await page.waitForFunction(id => window.scoresViewers.B.meshes.length > 0 && document.querySelector('#srcB .parts input') !== null, { timeout: 20000 }, other);
  // The search narrows the gallery.
  await page.type('#srcB .filter', other);
  assert.ok((await page.$$eval('#srcB .gallery img', is => is.map(i => i.dataset.id))).every(id => id.includes(other)), 'the search filters the gallery');
  await page.screenshot({ path: join(out, '7-gallery.png') });
  await page.close();
});
