"""Print one line with the passed/failed/skipped counts of every JUnit XML file under the given dirs."""

import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def main(dirs):
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    files = sorted({p.resolve() for d in dirs for p in Path(d).rglob("*.xml") if "pytest" in p.name
                    or p.parent.name == "test_results_all"})
    for path in files:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError:
            print(f"[test] unreadable result file {path}")
            totals["errors"] += 1
            continue
        suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
        for suite in suites:
            for key in totals:
                totals[key] += int(suite.get(key, 0))
    failed = totals["failures"] + totals["errors"]
    passed = totals["tests"] - failed - totals["skipped"]
    print(f"[test] SUMMARY: {passed} passed, {failed} failed, {totals['skipped']} skipped "
          f"({len(files)} result files)")
    return 1 if failed or not files else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
