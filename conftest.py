"""pytest configuration shared by tests/ and the notebooks (nbval).

The notebooks are committed with their outputs, because the documentation site shows them; nbdev-clean
blanks every cell's execution count. nbval would then call each such cell an "unrun reference cell with
outputs" and fail it. With --nbval-lax we compare no outputs anyway (except cells marked
NBVAL_CHECK_OUTPUT), so give those cells an execution count and let nbval run them normally.
"""


def pytest_collection_modifyitems(session, config, items):
    for item in items:
        cell = getattr(item, "cell", None)
        if cell is not None and getattr(cell, "execution_count", 0) is None and getattr(cell, "outputs", None):
            cell.execution_count = 1
