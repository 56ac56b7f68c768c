"""The generic registry: duplicates and unknown names are errors that say what is registered."""

import pytest

from legged_thermal.registry import Registry, RegistryError


def test_register_get_and_list() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("alpha", 1)
    reg.register("beta")(2)
    assert reg.get("alpha") == 1 and reg.get("beta") == 2
    assert reg.names() == ["alpha", "beta"] and "alpha" in reg and len(reg) == 2


def test_duplicate_is_an_error() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("alpha", 1)
    with pytest.raises(RegistryError, match="widget 'alpha' is already registered"):
        reg.add("alpha", 2)


def test_unknown_lists_registered_and_suggests() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("alpha", 1)
    reg.add("gamma", 3)
    with pytest.raises(
        RegistryError, match=r"unknown widget 'alpah' \(did you mean 'alpha'\?\); registered: alpha, gamma"
    ):
        reg.get("alpah")
