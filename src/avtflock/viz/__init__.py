"""Figures, videos and HTML pages of runs, sweeps and comparisons (the only matplotlib user).

Nothing is imported here; import the module you need:

- :mod:`avtflock.viz.run_figures` — the figures of one run (paper Fig. 4-9):
  ``plot_trajectories``, ``plot_positions_vs_time``, ``plot_ranges``,
  ``plot_interrobot_distances`` and ``save_figures`` (the five PNGs of a run directory, six
  with the safety filter: ``figure_files``); also the helpers every figure shares
  (``robot_colors``, ``shown_robots``, ``count_text``, ...).
- :mod:`avtflock.viz.error_figure` — the position-error figure of one run
  (``plot_estimation_error``, ``estimation_error.png``).
- :mod:`avtflock.viz.safety_figure` — the safety filter's interventions over time and the
  true distances it kept (``plot_safety``, ``safety_series``, ``safety.png``; runs with
  ``[safety] enabled``).
- :mod:`avtflock.viz.sweep_figures` — a sweep's metrics against its first swept key
  (``plot_sweep``, ``save_sweep_figures``).
- :mod:`avtflock.viz.compare_figures` — estimators compared (``plot_error_vs_time``,
  ``plot_rmse_vs_noise``, ``save_compare_figures`` for a
  :class:`~avtflock.experiments.compare.CompareResult`).
- :mod:`avtflock.viz.animate` — the video of a run (MP4, GIF; ``animate``, ``save_frame``);
  :mod:`avtflock.viz.animation_frame` draws its frames.
- :mod:`avtflock.viz.report` — the HTML report of a run (``write_report``), built from
  :mod:`avtflock.viz.html_blocks` (page, tables, images, plotly) and
  :mod:`avtflock.viz.trajectory_view` (the interactive view with a time slider).

``_figure_common`` (private) holds what the figures share: Agg canvases and PNG writing,
sizes, colours and styles, thinning of long series.
"""
