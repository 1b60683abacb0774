"""Every number hfo constants reports says how it was obtained (hfo_analysis.provenance)."""

from __future__ import annotations

from hfo_analysis.constants import HFOConstants
from hfo_analysis.provenance import CONSTANTS_PROVENANCE


def _carries_a_number(value: object) -> bool:
    if isinstance(value, bool) or value is None:
        return False
    if isinstance(value, int | float):
        return True
    if isinstance(value, list):
        return any(_carries_a_number(item) for item in value)
    if isinstance(value, dict):
        return any(_carries_a_number(item) for item in value.values())
    return False


def test_every_key_carrying_a_number_has_provenance(section6_constants: HFOConstants):
    data = section6_constants.to_dict()
    numeric = {key for key, value in data.items() if _carries_a_number(value) and key != "provenance"}
    assert numeric, "the constants carry numbers"
    assert numeric <= data["provenance"].keys(), sorted(numeric - data["provenance"].keys())
    assert data["provenance"].keys() <= data.keys(), "provenance only of reported keys"


def test_the_json_provenance_starts_with_the_one_declared_statement(section6_constants: HFOConstants):
    provenance = section6_constants.to_dict()["provenance"]
    assert provenance.keys() == CONSTANTS_PROVENANCE.keys()
    for key, entry in provenance.items():
        assert entry["method"].startswith(CONSTANTS_PROVENANCE[key]), key
        assert isinstance(entry["certified"], bool), key
    bound = section6_constants.bound
    assert provenance["M"]["certified"] is bound.certified and bound.method in provenance["M"]["method"]
