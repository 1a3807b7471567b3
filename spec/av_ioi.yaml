# AV-IoI: the audio and vision path only (Table 1, first row): the model of
# spec/ioi.yaml with the vision-only path (eqs. 3-5) removed; visual attention stays as
# the audio path's check of the speaker's face.
# Everything it keeps is written exactly as in spec/ioi.yaml.
format: ioi-spec
version: 1
name: av_ioi
doc: >
  AV-IoI. A person initiates interaction only by speaking while facing the robot
  (eq. 2, z_IoI = z_a); a silent gazer is never detected.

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
    doc: how long the frontal face has been held while monitoring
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

states:
  monitoring:
    initial: true
    doc: the robot monitors the person
  closing:
    doc: >
      the application has just ended the interaction (extension): for delta_close the
      person's speech and gaze start nothing (a goodbye said while still facing the robot)
  vocal_attention:
    doc: the person's speech has been heard and localized; the robot checks for the frontal face
  visual_attention:
    doc: >
      the speaker's frontal face is seen at the localized position (on this path the state
      is passed within the step that enters it)
  ioi:
    goal: true
    doc: initiation of interaction detected

transitions:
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
    doc: a person who is already speaking turns to face the robot
  - name: speaker_localized
    source: vocal_attention
    target: visual_attention
    guard: s and f and h
    path: audio
    paper: "IV-A: Otherwise, the localization component provides the user's position information, prompting the robot to transition to the visual attention state"
    doc: >
      the speech is this tracked person's (eq. 1) and their frontal face is seen at the
      localized position: the robot attends to them visually
  - name: audio_ioi
    source: visual_attention
    target: ioi
    guard: s and f and h and (ts == 0 or t1 == 0)
    path: audio
    paper: "eq. (2); IV-A: If the frontal face is detected at the localized position, the robot transitions to the IoI state"
    doc: z_a = 1 (eq. 2) on fresh evidence (a speech onset, or a face just turned to the robot during speech)
  - name: gaze_lost
    source: visual_attention
    target: monitoring
    guard: not (f and h)
    doc: the face turned away or the track was lost (on this path visual attention is passed within one step)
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
  - name: no_ioi_without_speech
    on_enter: ioi
    requires: s
    doc: AV-IoI never detects a silent person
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
  - name: no_new_ioi_from_the_same_speech
    after_leaving: ioi
    holding: s and f and h
    for: 10
    avoids: ioi
    doc: >
      after an IoI ends (the application's e), a person who goes on speaking and facing
      the robot - no new speech onset, no new turn of the face - does not re-enter IoI
      (checked over 10 s, past every timer's largest constant: so never)
  - name: speaking_while_facing_reaches_ioi
    from: monitoring
    when: s and f and h and not e and ts == 0
    goes_to: ioi
    doc: a tracked person who starts speaking while facing the robot reaches IoI in that step
