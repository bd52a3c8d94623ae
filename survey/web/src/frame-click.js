/*
 * jsPsych plugin "frame-click": the participant points at an arrow on a video's last frame.
 *
 * The last frame is shown frozen (drawn from the video into a canvas; if the browser cannot
 * seek, the arrows are drawn from their recorded positions instead).  Should every arrow have
 * left before the end, the last frame that still shows arrows is used (survey/study.py:click_frame).  A click selects the
 * nearest visible arrow (squared pixel distance, ties to the lowest index: the same rule the
 * server re-checks, survey/study.py:nearest_arrow), a ring marks it, another click changes it,
 * and "Confirm" ends the trial.
 */
var jsPsychFrameClick = (function (jspsych) {
  "use strict";
  const P = jspsych.ParameterType;

  const info = {
    name: "frame-click",
    version: "1.0.0",
    parameters: {
      /** Video sources (first playable is used); a blob: URL from a prefetch also works. */
      stimulus: { type: P.VIDEO, array: true, default: undefined },
      /** The per-video JSON (video_id, fps, width, height, n_frames, agents[…]). */
      video_json: { type: P.OBJECT, default: undefined },
      /** Text above the frame. */
      prompt: { type: P.HTML_STRING, default: "Click the arrow that moved in a weird way." },
      /** Label of the button that confirms the choice. */
      button_label: { type: P.STRING, default: "Confirm" },
      /** Displayed width of the frame in CSS pixels (height keeps the aspect ratio). */
      display_width: { type: P.INT, default: 640 },
    },
    data: {
      /** Arrow index chosen (nearest to the last click). */
      arrow: { type: P.INT },
      /** Last click in video pixels (column, row). */
      click_x: { type: P.FLOAT },
      click_y: { type: P.FLOAT },
      /** Number of clicks before confirming (corrections + 1). */
      n_clicks: { type: P.INT },
      /** ms from the frame appearing to "Confirm". */
      rt: { type: P.INT },
    },
  };

  /** The frame shown frozen: the last one on which an arrow is visible (normally the video's last). */
  function clickFrame(vj) {
    let end = -1;
    for (const a of vj.agents) if (a.x.length) end = Math.max(end, a.first_frame + a.x.length - 1);
    return end < 0 ? vj.n_frames - 1 : Math.min(vj.n_frames - 1, end);
  }

  /** Arrows visible on the click frame: {frame, arrows, x, y, heading}. */
  function lastFramePositions(vj) {
    const frame = clickFrame(vj);
    const out = { frame: frame, arrows: [], x: [], y: [], heading: [] };
    for (const a of vj.agents) {
      const k = frame - a.first_frame;
      if (k >= 0 && k < a.x.length) {
        out.arrows.push(a.arrow);
        out.x.push(a.x[k]);
        out.y.push(a.y[k]);
        out.heading.push(a.heading ? a.heading[k] : 0);
      }
    }
    return out;
  }

  /** Nearest arrow to (cx, cy); ties to the lowest arrow index (same as the server). */
  function nearestArrow(pos, cx, cy) {
    const order = pos.arrows.map((a, i) => i).sort((i, j) => pos.arrows[i] - pos.arrows[j]);
    let best = null, bestD = Infinity, bestI = -1;
    for (const i of order) {
      const dx = cx - pos.x[i], dy = cy - pos.y[i];
      const d = dx * dx + dy * dy;
      if (d < bestD) { best = pos.arrows[i]; bestD = d; bestI = i; }
    }
    return { arrow: best, index: bestI };
  }

  class FrameClickPlugin {
    constructor(jsPsych) { this.jsPsych = jsPsych; }

    trial(display_element, trial) {
      const vj = trial.video_json;
      const pos = lastFramePositions(vj);
      const W = vj.width, H = vj.height;
      const scale = trial.display_width / W;

      const wrap = document.createElement("div");
      wrap.className = "tw-frameclick";
      const prompt = document.createElement("div");
      prompt.className = "tw-prompt";
      prompt.innerHTML = trial.prompt;
      const canvas = document.createElement("canvas");
      canvas.id = "tw-frameclick-canvas";
      canvas.width = W; canvas.height = H;
      canvas.style.width = Math.round(W * scale) + "px";
      canvas.style.height = Math.round(H * scale) + "px";
      const status = document.createElement("div");
      status.className = "tw-status";
      status.id = "tw-frameclick-status";
      status.textContent = "No arrow selected yet.";
      const button = document.createElement("button");
      button.className = "jspsych-btn";
      button.id = "tw-frameclick-confirm";
      button.textContent = trial.button_label;
      button.disabled = true;
      wrap.append(prompt, canvas, status, button);
      display_element.appendChild(wrap);
      const ctx = canvas.getContext("2d");

      let frame = null;     // ImageBitmap-like source of the frozen last frame
      let choice = null, click = null, nClicks = 0;
      let t0 = performance.now();

      const drawArrowsFallback = () => {
        ctx.fillStyle = "#000"; ctx.fillRect(0, 0, W, H);
        ctx.fillStyle = "#fff";
        pos.arrows.forEach((a, i) => {
          const c = Math.cos(pos.heading[i]), s = Math.sin(pos.heading[i]);
          const x = pos.x[i], y = pos.y[i];
          ctx.beginPath();
          ctx.moveTo(x + 10 * c, y + 10 * s);
          ctx.lineTo(x - 6 * c - 6 * s, y - 6 * s + 6 * c);
          ctx.lineTo(x - 6 * c + 6 * s, y - 6 * s - 6 * c);
          ctx.closePath(); ctx.fill();
        });
      };
      const redraw = () => {
        if (frame) ctx.drawImage(frame, 0, 0, W, H); else drawArrowsFallback();
        if (choice !== null) {
          const i = choice.index;
          ctx.lineWidth = 3; ctx.strokeStyle = "#ffd400";
          ctx.beginPath(); ctx.arc(pos.x[i], pos.y[i], 18, 0, 2 * Math.PI); ctx.stroke();
          ctx.strokeStyle = "#00e5ff"; ctx.lineWidth = 2;
          ctx.beginPath();
          ctx.moveTo(click.x - 5, click.y); ctx.lineTo(click.x + 5, click.y);
          ctx.moveTo(click.x, click.y - 5); ctx.lineTo(click.x, click.y + 5);
          ctx.stroke();
        }
      };

      // the frozen last frame: seek a hidden, muted video to half a frame before its end
      const video = document.createElement("video");
      video.muted = true; video.preload = "auto"; video.playsInline = true;
      const src = trial.stimulus.map((s) => s);
      if (src[0].startsWith("blob:")) video.src = src[0];
      else for (const s of src) {
        const el = document.createElement("source");
        el.src = s; el.type = "video/" + s.split("?")[0].split(".").pop();
        video.appendChild(el);
      }
      let seeked = false;
      video.addEventListener("loadedmetadata", () => {
        // the middle of the click frame, never past the end of the file
        const t = (pos.frame + 0.5) / vj.fps;
        video.currentTime = Math.max(0, Math.min(t, video.duration - 0.5 / vj.fps));
      });
      video.addEventListener("seeked", () => {
        if (seeked) return;
        seeked = true; frame = video; redraw();
        canvas.dataset.ready = "frame";
      });
      const fallback = this.jsPsych.pluginAPI.setTimeout(() => {
        if (!seeked) { canvas.dataset.ready = "fallback"; redraw(); }
      }, 3000);
      redraw();
      video.load();

      canvas.addEventListener("click", (e) => {
        const r = canvas.getBoundingClientRect();
        const x = Math.min(W, Math.max(0, (e.clientX - r.left) * W / r.width));
        const y = Math.min(H, Math.max(0, (e.clientY - r.top) * H / r.height));
        click = { x: x, y: y };
        choice = nearestArrow(pos, x, y);
        nClicks += 1;
        status.textContent = "Arrow selected (yellow ring). Click elsewhere to change it, or confirm.";
        button.disabled = false;
        canvas.dataset.arrow = String(choice.arrow);
        redraw();
      });
      button.addEventListener("click", () => {
        if (choice === null) return;
        this.jsPsych.pluginAPI.clearAllTimeouts();
        video.removeAttribute("src"); video.load();
        display_element.innerHTML = "";
        this.jsPsych.finishTrial({
          arrow: choice.arrow, click_x: click.x, click_y: click.y, n_clicks: nClicks,
          rt: Math.round(performance.now() - t0),
        });
      });
    }

    /** Data-only simulation: a click on a random visible arrow, same data shape
     *  (drawn with jsPsych's generator, so jsPsych.randomization.setSeed makes it repeatable). */
    simulate(trial, simulation_mode, simulation_options, load_callback) {
      load_callback();  // the trial's on_load runs as in a real trial
      const pos = lastFramePositions(trial.video_json);
      const i = this.jsPsych.randomization.randomInt(0, pos.arrows.length - 1);
      const data = { arrow: pos.arrows[i], click_x: pos.x[i], click_y: pos.y[i], n_clicks: 1, rt: 1000 };
      Object.assign(data, simulation_options.data || {});
      this.jsPsych.finishTrial(data);
    }
  }
  FrameClickPlugin.info = info;
  FrameClickPlugin.lastFramePositions = lastFramePositions;
  FrameClickPlugin.nearestArrow = nearestArrow;
  return FrameClickPlugin;
})(jsPsychModule);
