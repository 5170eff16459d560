import pytest
from io_corpus import CASES, CORPUS

from metrology import IngestError, read_targets


def test_corpus_is_large_enough_and_complete():
    assert len(CASES) >= 20
    listed = {case.path.name for case in CASES}
    on_disk = {p.name for p in CORPUS.iterdir() if p.name != "EXPECTED.toml"}
    assert listed == on_disk
    assert any(not case.fatal for case in CASES)


@pytest.mark.parametrize("case", CASES, ids=[case.id for case in CASES])
def test_bad_input_gives_expected_error_or_warning(case):
    if case.fatal:
        with pytest.raises(IngestError) as info:
            read_targets(case.path, format=case.format, layout=case.layout)
        message = str(info.value)
        assert case.message in message
        assert "\n" not in message
        assert case.path.name in message or case.path.parent.name in message
    else:
        table = read_targets(case.path, format=case.format, layout=case.layout)
        assert len(table) > 0
        assert any(case.message in warning for warning in table.warnings), table.warnings
