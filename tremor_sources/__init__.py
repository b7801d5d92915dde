"""Signal sources of the loop, each a pure-Python core plus a thin FMU facade:

* ``tremor_source`` / ``tremorsource_fmu``: TremorSource.fmu: synthetic harmonic tremor
  torque (``synthetic_tremor``: Parkinsonian, essential or custom band; seeded) or a subject
  recording replayed as torque by inverse dynamics of the nominal hand, with its EMG
  envelopes (``recorded_tremor``, on ``tremor_data``'s loader); besides the true tremor for
  the plant it outputs what a delayed, noisy sensor reports, for the predictor
  (``observation``), and optionally the true future tremor for the oracle predictor;
* ``reference`` / ``referencetrajectory_fmu``: ReferenceTrajectory.fmu, quasi-periodic,
  constant or replayed references with the preview over the MPC horizon;
* ``user_intent`` / ``userintent_fmu``: UserIntent.fmu, the weak user PD of thesis eq. 3.28;
* ``harmonics``: the authors' sine + cosine generator shared by tremor and references;
* ``csv_table``, ``options``: CSV columns with errors naming file and column; mode checks.
"""
