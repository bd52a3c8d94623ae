/*
 * The questionnaire (paper, "Questionnaire"): consent and rules → demographics → training →
 * part 2 (weird arrow?) → part 3 (circled arrow human? naturalness).
 *
 * The server holds all state.  Each step asks /api/state where the participant is and runs
 * only what is left, one jsPsych run per trial, saving every answer before going on: a reload
 * or a closed browser resumes at the next unanswered trial.  A video that already started is
 * never replayed (its questions are asked again without it).  Window blur/focus and visibility
 * changes are sent to the server as events.
 */
(function () {
  "use strict";
  const TOKEN_KEY = "turingwalk_token";
  const root = document.getElementById("survey");
  const current = { part: 0, position: 0 };

  // ---------------------------------------------------------------- server calls
  async function api(method, path, body, { retries = 4 } = {}) {
    const headers = { "Content-Type": "application/json" };
    const token = localStorage.getItem(TOKEN_KEY);
    if (token) headers["X-Participant-Token"] = token;
    for (let attempt = 0; ; attempt++) {
      let res;
      try {
        res = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body),
                                  credentials: "omit", cache: "no-store" });
      } catch (err) {
        if (attempt >= retries) throw new Error("network error: " + err);
        await new Promise((r) => setTimeout(r, 500 * 2 ** attempt));
        continue;
      }
      if (res.status >= 500 && attempt < retries) {
        await new Promise((r) => setTimeout(r, 500 * 2 ** attempt));
        continue;
      }
      const data = await res.json().catch(() => ({}));
      if (!res.ok) {
        const err = new Error((data.error || res.statusText) + (data.field ? " (" + data.field + ")" : ""));
        err.status = res.status;
        throw err;
      }
      return data;
    }
  }
  function event(type) {
    if (!localStorage.getItem(TOKEN_KEY)) return;
    api("POST", "api/event", { type, part: current.part, position: current.position,
                               t_ms: Math.round(performance.now()) }, { retries: 1 }).catch(() => {});
  }
  window.addEventListener("blur", () => event("blur"));
  window.addEventListener("focus", () => event("focus"));
  document.addEventListener("visibilitychange", () => event(document.hidden ? "hidden" : "visible"));
  document.addEventListener("fullscreenchange", () => event(document.fullscreenElement ? "fullscreenenter" : "fullscreenexit"));
  // no context menu on videos (Chromium's offers play/pause and "show controls")
  document.addEventListener("contextmenu", (e) => { if (e.target.tagName === "VIDEO") e.preventDefault(); });
  if (navigator.mediaSession) {
    for (const a of ["pause", "seekbackward", "seekforward", "seekto", "previoustrack"]) {
      try { navigator.mediaSession.setActionHandler(a, () => {}); } catch (e) { /* unsupported */ }
    }
  }

  // ---------------------------------------------------------------- helpers
  function esc(s) {
    return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
  }
  const VIDEO_EXT = (function () {
    const v = document.createElement("video");
    const webm = v.canPlayType('video/webm; codecs="vp9"');
    const mp4 = v.canPlayType('video/mp4; codecs="avc1.42E01E"');
    return webm === "probably" && mp4 !== "probably" ? ["webm", "mp4"] : ["mp4", "webm"];
  })();
  function sources(set, id) { return VIDEO_EXT.map((e) => "videos/" + set + "/" + encodeURIComponent(id) + "." + e); }

  /** Prefetch a part's videos into blob: URLs (a stalling stream would be an unwanted pause). */
  const blobs = new Map();
  async function prefetch(urls) {
    const todo = urls.filter((u) => !blobs.has(u));
    if (!todo.length) return;
    root.innerHTML = '<div class="tw-loading"><p>Loading videos…</p><progress id="tw-progress" max="' +
      todo.length + '" value="0"></progress></div>';
    let done = 0;
    const worker = async () => {
      while (todo.length) {
        const u = todo.shift();
        try {
          const r = await fetch(u);
          if (r.ok) blobs.set(u, URL.createObjectURL(await r.blob()));
        } catch (e) { /* streams from the server instead */ }
        done++;
        const p = document.getElementById("tw-progress");
        if (p) p.value = done;
      }
    };
    await Promise.all([worker(), worker(), worker()]);
    root.innerHTML = "";
  }
  function stim(set, id) {
    const s = sources(set, id);
    return blobs.has(s[0]) ? [blobs.get(s[0])] : s;
  }

  /** Run one small jsPsych timeline and return its trial data. */
  async function run(timeline) {
    root.innerHTML = "";
    const jsPsych = initJsPsych({ display_element: root });
    await jsPsych.run(timeline);
    const out = jsPsych.data.get().values();
    root.innerHTML = "";
    return out;
  }

  /** A video trial: autoplay, no controls, answers only after the end, no pausing. */
  function videoTrial(stimulus, prompt, choices) {
    return {
      type: jsPsychVideoButtonResponse,
      stimulus, prompt, choices,
      autoplay: true, controls: false, width: 640,
      response_allowed_while_playing: false,
      on_load: () => {
        const v = document.getElementById("jspsych-video-button-response-stimulus");
        if (!v) return;
        v.disablePictureInPicture = true;
        v.setAttribute("controlsList", "nodownload noplaybackrate noremoteplayback");
        v.addEventListener("pause", () => {
          if (!v.ended && !v.classList.contains("responded")) { event("video_paused"); v.play().catch(() => {}); }
        });
        v.addEventListener("ended", () => { root.dataset.videoEnded = "1"; });
        root.dataset.videoEnded = "0";
      },
    };
  }

  function page(html, button) {
    return { type: jsPsychHtmlButtonResponse, stimulus: html, choices: [button || "Continue"] };
  }

  // ---------------------------------------------------------------- steps
  const RULES = "<ol class='tw-rules'><li>You cannot pause a video.</li>" +
    "<li>You can watch each video only once.</li>" +
    "<li>Please complete the test without interruptions or distractions.</li></ol>";

  async function consent() {
    await run([{
      type: jsPsychInstructions, show_clickable_nav: true, allow_backward: true, button_label_next: "Next",
      pages: [
        "<h1>Video study on walking agents</h1><p>You will watch short videos of people walking, " +
        "shown as arrows, and answer a few questions about how they move. It takes about 20 minutes.</p>" +
        "<p>Your answers are stored anonymously.</p>",
        "<h2>Three rules</h2>" + RULES,
      ],
    }, page("<p>I have read the rules and agree to take part.</p>", "I agree")]);
    const r = await api("POST", "api/start", { consent: true });
    localStorage.setItem(TOKEN_KEY, r.token);
  }

  async function demographics() {
    const likert = [1, 2, 3, 4, 5].map((k) =>
      "<label class='tw-likert'><input type='radio' name='robotics_experience' value='" + k + "' required> " + k +
      (k === 1 ? " (no experience)" : k === 5 ? " (expert)" : "") + "</label>").join(" ");
    for (;;) {
      const [d] = await run([{
        type: jsPsychSurveyHtmlForm,
        preamble: "<h2>About you</h2>",
        html: "<p><label>Gender <select name='gender' required><option value=''>choose…</option>" +
          "<option value='female'>female</option><option value='male'>male</option>" +
          "<option value='other'>other</option><option value='prefer_not_to_say'>prefer not to say</option>" +
          "</select></label></p>" +
          "<p><label>Age <input type='number' name='age' min='16' max='100' step='1' required></label></p>" +
          "<p>Professional experience in robotics:<br>" + likert + "</p>",
        button_label: "Continue",
      }]);
      const resp = d.response;
      try {
        await api("POST", "api/demographics", {
          gender: resp.gender, age: parseInt(resp.age, 10), robotics_experience: parseInt(resp.robotics_experience, 10),
        });
        return;
      } catch (err) {
        if (err.status === 409) return;  // already recorded (e.g. a double submit)
        await run([page("<p class='tw-error'>" + esc(err.message) + "</p>", "Try again")]);
      }
    }
  }

  async function training(state) {
    const urls = state.training.map((id) => sources("training", id)[0]);
    await run([page("<h2>Training</h2><p>These videos show how the scenes look: first a real street, " +
      "then the same people as arrows. Watch each to the end.</p>" + RULES, "Start training")]);
    await prefetch(urls);
    for (const id of state.training) {
      await run([videoTrial(stim("training", id), "<p>Training video</p>", ["Continue"])]);
    }
    await api("POST", "api/training_done", {});
  }

  async function part2Trial(t) {
    current.part = 2; current.position = t.position;
    const q = "<p class='tw-question'>Did you notice an arrow moving in a weird way?</p>";
    let rows;
    if (t.started) {  // interrupted earlier: ask again without replaying the video
      rows = await run([{ type: jsPsychHtmlButtonResponse,
        stimulus: "<p>This video was interrupted earlier and is not shown again.</p>" + q, choices: ["Yes", "No"] }]);
    } else {
      await api("POST", "api/trial_start", { part: 2, position: t.position, video_id: t.video_id });
      rows = await run([videoTrial(stim("part2", t.video_id), q, ["Yes", "No"])]);
    }
    const weird = rows[0].response === 0 ? 1 : 0;
    const body = { part: 2, position: t.position, video_id: t.video_id, weird, rt_ms: rows[0].rt, resumed: t.started };
    if (weird) {
      const vj = await api("GET", "videos/" + encodeURIComponent(t.video_id) + ".json");
      const [c] = await run([{ type: jsPsychFrameClick, stimulus: stim("part2", t.video_id), video_json: vj,
        prompt: "<p>Here is the end of the video, frozen. Click the arrow that moved in a weird way. " +
                "You can click again to change your choice.</p>" }]);
      Object.assign(body, { weird_agent: c.arrow, click_x: c.click_x, click_y: c.click_y });
    }
    await api("POST", "api/answer", body);
  }

  async function part3Trial(t) {
    current.part = 3; current.position = t.position;
    const q = "<p class='tw-question'>Is the circled arrow a real pedestrian?</p>";
    let rows;
    if (t.started) {
      rows = await run([{ type: jsPsychHtmlButtonResponse,
        stimulus: "<p>This video was interrupted earlier and is not shown again.</p>" + q, choices: ["Yes", "No"] }]);
    } else {
      await api("POST", "api/trial_start", { part: 3, position: t.position, video_id: t.video_id });
      rows = await run([videoTrial(stim("part3", t.video_id), q, ["Yes", "No"])]);
    }
    const [n] = await run([{
      type: jsPsychSurveyLikert,
      questions: [{ prompt: "How natural was the motion of the circled arrow?", name: "naturalness", required: true,
        labels: ["1<br>completely unnatural", "2", "3", "4", "5<br>completely natural"] }],
      button_label: "Continue",
    }]);
    await api("POST", "api/answer", { part: 3, position: t.position, video_id: t.video_id,
      judged_human: rows[0].response === 0 ? 1 : 0, naturalness: n.response.naturalness + 1,
      rt_ms: rows[0].rt, resumed: t.started });
  }

  async function part(state, k) {
    const trials = state["part" + k].filter((t) => !t.answered);
    if (!trials.length) return;
    const intro = k === 2
      ? "<h2>Part 2</h2><p>You will see " + state.part2.length + " videos. After each one, say whether you " +
        "noticed an arrow moving in a weird way; if so, click that arrow on the last frame.</p>"
      : "<h2>Part 3</h2><p>You will see the same videos again, in a new order, with one arrow circled in red. " +
        "Say whether it is a real pedestrian and how natural its motion was.</p>";
    if (trials.length === state["part" + k].length) await run([page(intro + RULES, "Start")]);
    await prefetch(trials.filter((t) => !t.started).map((t) => sources("part" + k, t.video_id)[0]));
    for (const t of trials) await (k === 2 ? part2Trial(t) : part3Trial(t));
  }

  async function main() {
    try {
      let state = null;
      if (localStorage.getItem(TOKEN_KEY)) {
        try { state = await api("GET", "api/state"); } catch (err) {
          if (err.status !== 401) throw err;
          localStorage.removeItem(TOKEN_KEY);
        }
      }
      if (!state) { await consent(); state = await api("GET", "api/state"); }
      if (!state.demographics) { await demographics(); state = await api("GET", "api/state"); }
      if (!state.training_done) { await training(state); state = await api("GET", "api/state"); }
      await part(state, 2);
      state = await api("GET", "api/state");
      await part(state, 3);
      state = await api("GET", "api/state");
      current.part = 0; current.position = 0;
      root.innerHTML = "<div class='tw-done' id='tw-done'><h2>Thank you!</h2><p>Your answers are saved. " +
        "You can close this window.</p><p>Your participant code: <code>" + esc(state.participant_id) +
        "</code></p></div>";
    } catch (err) {
      root.innerHTML = "<div class='tw-error' id='tw-error'><p>Something went wrong: " + esc(err.message) +
        "</p><p>Reload the page to continue where you left off.</p></div>";
    }
  }
  main();
})();
