"""Records: what is written down about sessions, and how it is written.

* :mod:`~caresser_gym.records.io`: atomic file writes and JSON reading.
* :mod:`~caresser_gym.records.logs`: the session-log schema, validated once into arrays.
* :mod:`~caresser_gym.records.episodes`: padded episodes, and their conversions to and from
  session logs and :class:`irl.Demonstrations`.
"""
