"""How many values ``tocopt.SolverSettings`` holds, nested settings counted by their fields.

    python benchmarks/settings_count.py
"""

import dataclasses

import tocopt


def count(settings) -> int:
    """Leaf fields of a settings dataclass (a nested settings object counts its own)."""
    n = 0
    for f in dataclasses.fields(settings):
        value = getattr(settings, f.name)
        n += count(value) if dataclasses.is_dataclass(value) else 1
    return n


if __name__ == "__main__":
    s = tocopt.SolverSettings()
    print(f"SolverSettings: {count(s)} values "
          f"({', '.join(f'{f.name} {count(getattr(s, f.name))}' for f in dataclasses.fields(s) if dataclasses.is_dataclass(getattr(s, f.name)))})")
