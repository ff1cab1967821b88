"""The session app: CARESSER in situ, a therapist and a patient at a (touch-screen) board.

``caresser app --run DIR`` serves two pages on this machine (Flask, the ``app`` extra):

* the therapist's page: the questionnaire (Fig. 6, Table 3), therapist sessions (the therapist
  chooses the assistance before each move), robot sessions (the policy chooses; the therapist
  rates each action 1..5, Sect. 6.8), the history and the plots of the run;
* the patient's page: the 5 x 4 board with the rule, the robot's assistance as Table 1's
  utterance (text and speech) and gesture (a highlight), touch or click to move a token.

Modules, in the order a request goes through them: :mod:`~caresser_gym.app.server` (pages, API,
access control, the background Alg. 3 job), :mod:`~caresser_gym.app.rundir` (the run
directory's files), :mod:`~caresser_gym.app.session` (a live session's state machine over the
exercise's rules), :mod:`~caresser_gym.app.assistance` (Table 1 on a tablet),
:mod:`~caresser_gym.app.core` (the only module importing the rest of caresser_gym: the
loop of :mod:`caresser_gym.loop`, the run directory's lock of :mod:`caresser_gym.records.lock`).

This package imports nothing at import time, so that importing it needs no Flask.
"""
