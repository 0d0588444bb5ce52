#!/usr/bin/env python3
"""
Keep the README's parameter tables equal to the nodes' parameter descriptors.

The README holds blocks ``<!-- params: module:Class [prefix] -->`` ... ``<!-- /params -->``;
each is the Markdown table that ``driveby_common.config.markdown_table`` renders from
the config dataclass the node declares its parameters from.

    python ros2_ws/scripts/readme_params.py            # rewrite README.md in place
    python ros2_ws/scripts/readme_params.py --check    # exit 1 if README.md is stale
"""
import argparse
from pathlib import Path
import re
import sys

from driveby_common.config import load_class, markdown_table

README = Path(__file__).resolve().parents[2] / 'README.md'
BLOCK = re.compile(r'(<!-- params: (\S+)(?: (\S+))? -->\n)(.*?)(<!-- /params -->)', re.S)


def render(text):
    """Return ``text`` with every parameter block regenerated."""
    def table(match):
        cls = load_class(match.group(2))
        return match.group(1) + markdown_table(cls, match.group(3) or '') + match.group(5)
    return BLOCK.sub(table, text)


def main(argv=None):
    """Rewrite or check README.md."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--check', action='store_true', help='only check; exit 1 when stale')
    args = ap.parse_args(argv)
    text = README.read_text()
    new = render(text)
    if args.check:
        if new != text:
            print('README.md parameter tables are stale: run '
                  'ros2_ws/run.sh python ros2_ws/scripts/readme_params.py', file=sys.stderr)
            return 1
        return 0
    README.write_text(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())
