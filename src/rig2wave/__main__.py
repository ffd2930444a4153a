from rig2wave.cli import main

raise SystemExit(main())
