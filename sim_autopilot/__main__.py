"""``python -m sim_autopilot`` runs the ``sim-autopilot`` command."""

from sim_autopilot.cli import main

raise SystemExit(main())
