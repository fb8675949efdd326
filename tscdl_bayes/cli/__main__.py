import sys

from tscdl_bayes.cli import main

sys.exit(main())
