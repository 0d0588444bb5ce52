#!/usr/bin/env python3
"""
Reproduce the seed paper's four case studies offline (``make reproduce``).

A thin call into :mod:`driveby_studies.reproduce` (also ``ros2 run driveby_studies
reproduce``); see there for the cases and the options.

    python ros2_ws/scripts/reproduce.py --out out/reproduce
"""
import sys

from driveby_studies.reproduce import main

if __name__ == '__main__':
    sys.exit(main())
