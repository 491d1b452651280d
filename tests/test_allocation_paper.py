"""The allocation section of ``mrctrl paper``."""

import re
import time

from controllers.allocation.paper import FIGURE, paper_section


def test_paper_section_writes_table_and_figure(tmp_path):
    t0 = time.perf_counter()
    md = paper_section(tmp_path / "allocation", progress=False)
    assert time.perf_counter() - t0 < 60  # a loose guard; the section takes ~2 s
    assert (tmp_path / "allocation" / FIGURE).stat().st_size > 10_000
    assert f"]({FIGURE})" in md  # linked relatively
    assert "E_B⁻¹" in md and "rank 4" in md  # the flat Hexa X refuses eq. 17, with the reason
    rows = [line for line in md.splitlines() if line.startswith("| attainable")]
    assert rows and all(line.count("exact") == 5 for line in rows)  # every method exact when attainable
    # saturating requests: the QP's wrench error is never above E_B^-1's (the first table)
    wrench_table = md.split("Roll/pitch torque error")[0]
    for line in wrench_table.splitlines():
        if line.startswith("| saturating"):
            cells = [c.strip() for c in line.split("|")[3:-1]]
            values = [0.0 if c == "exact" else float(c) for c in cells]
            assert values[0] <= values[2] + 1e-12, line
    assert re.search(r"\| rotor failure \| hover, motor 1 failed \| [0-9.e+-]+ \| exact", md)  # priorities
