"""The evaluation harness: the paper's experiments and texrel's reports on
top of the core library (which never imports it).

``experiment`` (§IV run together), ``protocol`` (§IV-B: splits, forests,
configurations), ``studies`` (§IV-C and the rows), ``curves`` (§IV-D, F),
``validation`` (how the defaults are chosen), ``features_cache`` (the
signatures they share on disk), ``results`` (their records), ``report``
and ``figures`` (``report.md`` and its plots), ``pose_eval`` (§V on
tables), ``robustness`` and ``open_set`` (clutter and unseen objects),
``cues`` (what each configuration can tell apart),
``realism`` (one effect off at a time), ``sensor_stats`` (simulated against
real depth), ``segment_report``, ``checks`` (the integrators' asserts) and
``cli`` (their verbs of the ``texrel`` command line).
"""
