import sys

from apf_multi.cli import main

sys.exit(main())
