# Full-IoI: the initiation-of-interaction model of Yun et al., Sections III-IV, Fig. 3.
# One machine runs per tracked person. The model page (docs/model.md) maps every
# equation and backward transition of the paper to the lines below.
format: ioi-spec
version: 1
name: ioi
doc: >
  Full-IoI. A person initiates interaction either by speaking while facing the
  robot (audio and vision path, eq. 2) or by facing it for delta_t1 + delta_t2
  (vision-only path, eqs. 3-5); z_IoI = z_a or z_v (eq. 6).

inputs:
  s:
    doc: speech source associated with this person by eq. (1) (localization within delta_l)
  f:
    doc: frontal face of this person toward the robot (head-pose face direction)
  h:
    doc: this person is tracked by person detection and tracking
    presence: true
  e:
    doc: >
      end of interaction requested by the application (extension; leave false to
      reproduce the paper, whose IoI state is never left)

parameters:
  delta_t1:
    value: 2.0
    unit: s
    doc: frontal-face time to enter visual attention (eq. 3; paper range 2-3 s)
  delta_t2:
    value: 2.0
    unit: s
    doc: further frontal-face time in visual attention to reach IoI (eq. 4; paper range 2-3 s)
  delta_l:
    value: 12.0
    unit: deg
    doc: >
      largest angle between a sound's direction and the speaker (eq. 1; used by
      localization): chosen with the perception defaults on the home family's
      training seeds (docs/perception.md; with the cosine metric the sound goes to
      the person nearest its direction, so a wider angle only admits sounds that
      nobody nearer could have made); the paper's typical 15 deg is the paper preset's
  delta_v:
    value: 0.0
    unit: s
    doc: >
      how long vocal attention waits for the speaker's frontal face (extension; 0 is
      the paper's immediate check)
  delta_away:
    value: 2.0
    unit: s
    doc: >
      how long a person in IoI may face away before the IoI ends (extension: the
      paper does not say how IoI ends). 2 s was chosen with the perception defaults
      on the home family's training seeds: it keeps an interaction through short
      look-aways and lets a person who looked away initiate again a few seconds
      later (docs/model.md); the paper preset uses 3 s
  delta_close:
    value: 3.0
    unit: s
    doc: >
      how long after the application ends an interaction (e) the same person cannot
      initiate again (extension): their reply to the robot's goodbye, said while still
      facing it, is not a new initiation. 3 s was chosen with the perception defaults
      on the home family's training seeds (docs/model.md); 0 returns to monitoring at
      once (the paper preset: the paper has no e)

timers:
  t1:
    runs_while: f and h
    reset_on_enter: [monitoring]
    doc: how long the frontal face has been held while monitoring (eq. 3)
  t2:
    runs_while: f and h
    reset_on_enter: [visual_attention]
    doc: time since entering visual attention, while the face is held (eq. 4)
  ts:
    runs_while: s and h
    doc: how long this person's current speech has lasted (0 at its onset)
  tv:
    runs_while: s and h
    reset_on_enter: [vocal_attention]
    doc: time spent in vocal attention
  ta:
    runs_while: h and not f
    reset_on_enter: [ioi]
    doc: how long the person in IoI has not faced the robot
  tc:
    runs_while: h
    reset_on_enter: [closing]
    doc: time since the application ended the interaction (in closing)
  tf:
    runs_while: f
    doc: observer only (read by invariants, never by a guard) - how long the frontal face has been held

states:
  monitoring:
    initial: true
    doc: the robot monitors the person (Sec. IV, "Initially, the robot is on the monitoring state")
  closing:
    doc: >
      the application has just ended the interaction (extension): for delta_close the
      person's speech and gaze start nothing (a goodbye said while still facing the robot)
  vocal_attention:
    doc: the person's speech has been heard and localized; the robot checks for the frontal face
  visual_attention:
    doc: the person has faced the robot for delta_t1; the robot measures t2
  ioi:
    goal: true
    doc: initiation of interaction detected

transitions:
  # --- audio and vision path (Sec. IV-A, dashed line of Fig. 3)
  - name: speech_onset
    source: monitoring
    target: vocal_attention
    guard: s and h and ts == 0
    path: audio
    paper: "IV-A: When a user begins speaking ... the robot transitions to the vocal attention state"
    doc: a tracked person begins speaking
  - name: faces_while_speaking
    source: monitoring
    target: vocal_attention
    guard: s and f and h and ts > 0 and t1 == 0
    path: audio
    paper: "eq. (2): z_a(s, f, h) = 1 for s = 1, f = 1 and h = 1"
    doc: >
      a person who is already speaking turns to face the robot (z_a is a level:
      it becomes 1 when f rises during speech)
  - name: speaker_localized
    source: vocal_attention
    target: visual_attention
    guard: s and f and h
    path: audio
    paper: "IV-A: Otherwise, the localization component provides the user's position information, prompting the robot to transition to the visual attention state"
    doc: >
      the speech is this tracked person's (eq. 1) and their frontal face is seen at the
      localized position: the robot attends to them visually (the dashed line of Fig. 3
      goes through visual attention)
  - name: speech_lost
    source: vocal_attention
    target: monitoring
    guard: not (s and h)
    doc: >
      the speech or the track ended before the frontal face was seen (extension: the
      paper's robot-level "no tracked person" case is eq. (1)'s rejection - a sound that no
      tracked person is near, such as a TV or radio, never sets anybody's s)
  - name: no_frontal_face
    source: vocal_attention
    target: monitoring
    guard: s and h and not f and tv >= delta_v
    paper: "IV-A (backward): If ... fail to detect the frontal face of the user who speaks ..., the robot's state also returns to the monitoring state"
    doc: the speaker does not face the robot (talking to someone else)
  # --- vision-only path (Sec. IV-B, solid line of Fig. 3)
  - name: gaze_held
    source: monitoring
    target: visual_attention
    guard: f and h and t1 >= delta_t1 and not (s and ts == 0)
    path: vision
    paper: "eq. (3): z_v1(t1) = 1 for t1 >= delta_t1"
    doc: the frontal face has been held for delta_t1 (a speech onset at that instant takes the audio path)
  - name: gaze_ioi
    source: visual_attention
    target: ioi
    guard: f and h and t2 >= delta_t2 and not (s and (ts == 0 or t1 == 0))
    path: vision
    paper: "eqs. (4)-(5): z_v2(t2) = 1 for t2 >= delta_t2; z_v = z_v1 and z_v2"
    doc: >
      the face is still held delta_t2 after entering visual attention (a speech onset at
      that instant takes the audio path; a speech that began before the gaze does not
      stop it: the gaze itself is the evidence)
  - name: audio_ioi
    source: visual_attention
    target: ioi
    guard: s and f and h and (ts == 0 or t1 == 0)
    path: audio
    paper: "eq. (2) and eq. (6): z_IoI = z_a or z_v; IV-A: If the frontal face is detected at the localized position, the robot transitions to the IoI state"
    doc: >
      z_a = 1 (eqs. 2 and 6) on fresh evidence: a speech onset (ts == 0) or a face that
      has just turned to the robot during speech (t1 == 0), as on the audio path or when a
      person in visual attention starts speaking; a speech that began before the gaze
      (as after an IoI that has ended) is not new evidence
  - name: gaze_lost
    source: visual_attention
    target: monitoring
    guard: not (f and h)
    paper: "IV-B (backward): Otherwise, the robot state returns to the initial monitoring state"
    doc: the face turned away (or the track was lost) before delta_t2
  # --- how IoI ends (extension: the paper's IoI state is final)
  - name: person_lost
    source: ioi
    target: monitoring
    guard: not h
    doc: the person is no longer tracked
  - name: interaction_ended
    source: ioi
    target: closing
    guard: h and e
    doc: the application ended the interaction
  - name: closed
    source: closing
    target: monitoring
    guard: not h or tc >= delta_close
    doc: >
      the goodbye time is over (or the person is gone); a speech or a gaze that goes on is
      not fresh evidence (ts keeps counting, t1 restarts in monitoring)
  - name: looked_away
    source: ioi
    target: monitoring
    guard: h and not e and ta >= delta_away
    doc: the person has not faced the robot for delta_away

invariants:
  - name: closing_starts_nothing
    from: closing
    when: h and tc < delta_close
    goes_to: closing
    doc: >
      for delta_close after the application ends an interaction, nothing the person does
      (speaking, facing the robot) starts a new one
  - name: no_ioi_without_frontal_face
    on_enter: ioi
    requires: f
    doc: IoI is entered only in a step where the person's frontal face is seen
  - name: no_ioi_without_tracked_person
    on_enter: ioi
    requires: h
    doc: IoI is entered only for a tracked person
  - name: vision_ioi_needs_sustained_gaze
    on_enter: ioi
    path: vision
    requires: tf >= delta_t1 + delta_t2
    doc: the vision-only path needs the frontal face held for at least delta_t1 + delta_t2
  - name: face_loss_ends_visual_attention
    from: visual_attention
    when: not f
    goes_to: monitoring
    doc: losing the face in visual attention returns to monitoring
  - name: vocal_attention_needs_evidence
    while_in: vocal_attention
    requires: s and h
    doc: vocal attention never outlives its evidence (the person's speech and track)
  - name: vocal_timeout_returns_to_monitoring
    from: vocal_attention
    when: s and h and not f and tv >= delta_v
    goes_to: monitoring
    doc: a speaker who does not face the robot within delta_v is dropped back to monitoring
  - name: looking_away_ends_ioi
    from: ioi
    when: h and not e and ta >= delta_away
    goes_to: monitoring
    doc: facing away for delta_away ends the IoI (timeouts return to monitoring)
  - name: speaking_while_facing_reaches_ioi
    from: monitoring
    when: s and f and h and not e and ts == 0
    goes_to: ioi
    doc: a tracked person who starts speaking while facing the robot reaches IoI in that step
  - name: no_new_ioi_from_the_same_speech
    after_leaving: ioi
    holding: s and f and h
    for: delta_close + delta_t1 + delta_t2
    avoids: ioi
    doc: >
      after an IoI ends (the application's e), a person who goes on speaking and facing
      the robot - no new speech onset, no new turn of the face - does not re-enter IoI
      within delta_close + delta_t1 + delta_t2 (the goodbye time, then a new gaze): a new
      IoI needs fresh evidence
  - name: no_new_ioi_from_the_same_gaze
    after_leaving: ioi
    holding: f and h and not s
    for: delta_close + delta_t1 + delta_t2
    avoids: ioi
    doc: >
      after an IoI ends, the gaze that goes on does not start a new one before it has been
      held delta_t1 + delta_t2 again after the goodbye time (t1 restarts on entering
      monitoring)
  - name: sustained_gaze_reaches_ioi
    holding: f and h and not e
    within: delta_close + delta_t1 + delta_t2
    reaches: ioi
    doc: >
      a person tracked and facing the robot for delta_t1 + delta_t2 (after a goodbye time,
      delta_close more) always reaches IoI
