from pathlib import Path

from snakeshape.experiments.config_doc import key_tables

DOC = Path(__file__).resolve().parents[2] / "docs" / "configuration.md"


def test_configuration_doc_lists_every_key_with_its_bound():
    """docs/configuration.md holds the tables generated from the dataclasses and bounds."""
    assert key_tables() in DOC.read_text()
