"""The registry: stable names, documented methods, declared traits."""

import re

import pytest

import integrators
from integrators.registry import FAMILIES, REGISTRY, describe
from suites.base import Param


@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_registered_method_is_documented_and_has_traits(name):
    method = integrators.get(name)
    assert type(method).__doc__ and len(type(method).__doc__.strip()) > 20
    assert type(method).__module__ and __import__(type(method).__module__, fromlist=["_"]).__doc__
    row = describe(name)
    assert isinstance(row["symplectic"], bool) and isinstance(row["implicit"], bool)
    assert row["order"] is None or row["order"] >= 1
    hash(method)  # settings are static: usable as jit static arguments


def test_family_members_beyond_the_listed_ones_resolve():
    assert integrators.get("spectral-legendre-40").degree == 39
    assert integrators.get("sprk-gauss-5").order == 10
    assert integrators.get("galerkin-cheb-6-lobatto-7").order == 12
    assert integrators.get("galerkin-cheb-6-lobatto-9").order is None  # not established: measure it


def test_same_name_same_method():
    assert integrators.get("spectral-cheb-25") == integrators.get("spectral-cheb-25")


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(KeyError, match="unknown integrator 'sprk-gauss'.*stormer-verlet"):
        integrators.get("sprk-gauss")


def test_options_reach_the_method():
    assert integrators.get("sprk-gauss-2", tol=1e-10, max_iter=7).newton.max_iter == 7
    assert integrators.get("dop853", rtol=1e-6).rtol == 1e-6


@pytest.mark.parametrize("family", list(FAMILIES))
def test_family_docs(family):
    assert FAMILIES[family].doc


@pytest.mark.parametrize(("param", "raw", "value"), [
    (Param(32, "", int), "1e5", 100000), (Param(32, "", int), 7, 7), (Param(0.5, ""), "2.5", 2.5),
    (Param(False, "", bool), "true", True), (Param(False, "", bool), "0", False), (Param(False, "", bool), 1.0, True),
    (Param("B", "", str, ("A", "B")), "A", "A"),
], ids=["int-from-float-text", "int", "float", "bool-text", "bool-digit", "bool-from-old-float", "choice"])
def test_typed_parameters_parse(param, raw, value):
    parsed = param.parse(raw, "x")
    assert parsed == value and type(parsed) is type(value)


@pytest.mark.parametrize(("param", "raw", "message"), [
    (Param(32, "", int), "2.5", "parameter `x`: '2.5' is not an integer"),
    (Param(0.5, ""), "nan", "parameter `x`: 'nan' is not a finite number"),
    (Param(0.5, ""), True, "is not a finite number"),
    (Param(False, "", bool), "maybe", "is not true or false"),
    (Param("B", "", str, ("A", "B")), "C", "parameter `x`: 'C' is not one of A, B"),
], ids=["int", "float-nan", "float-bool", "bool", "choice"])
def test_bad_parameter_values_name_what_is_allowed(param, raw, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        param.parse(raw, "x")
