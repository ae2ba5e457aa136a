"""The alias and nesting guards of the YAML reader."""

import pytest

from trajgen import yamlsource as ys
from trajgen.errors import ConfigError


def test_a_large_file_without_aliases_is_no_alias_bomb(monkeypatch):
    # Today the guard counts every node, so a big alias-free file is blamed on aliases.
    monkeypatch.setattr(ys, "MAX_NODES", 100)
    root = ys.compose("big.yaml", "values: [" + ", ".join(["0"] * 1000) + "]\n")
    assert len(root.value[0][1].value) == 1000


def test_aliases_are_counted_by_the_nodes_they_add(monkeypatch):
    monkeypatch.setattr(ys, "MAX_NODES", 100)
    home = "home: &home [" + ", ".join(["0"] * 9) + "]\n"  # 10 nodes; each alias adds 10
    ys.compose("ok.yaml", home + "uses: [" + ", ".join(["*home"] * 10) + "]\n")
    with pytest.raises(ConfigError, match="aliases expand to too many nodes"):
        ys.compose("bomb.yaml", home + "uses: [" + ", ".join(["*home"] * 11) + "]\n")


def test_deep_nesting_is_refused_not_a_recursion_error():
    depth = ys.MAX_DEPTH + 1
    with pytest.raises(ConfigError, match=f"nested more than {ys.MAX_DEPTH} levels deep"):
        ys.compose("deep.yaml", "[" * depth + "]" * depth + "\n")
    ys.compose("deep.yaml", "[" * (ys.MAX_DEPTH - 1) + "]" * (ys.MAX_DEPTH - 1) + "\n")
