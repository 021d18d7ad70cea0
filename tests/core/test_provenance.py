"""source_revision: the commit of the checkout, and None outside git."""

import subprocess

from o2o_core.platform import provenance


def test_source_revision_names_the_checked_out_commit():
    head = subprocess.run(["git", "-C", str(provenance._ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    rev = provenance.source_revision()
    if head.returncode != 0:            # an installed copy without git
        assert rev == {"commit": None, "dirty": None}
    else:
        assert rev["commit"] == head.stdout.strip() and isinstance(rev["dirty"], bool)


def test_source_revision_outside_a_checkout_is_none(tmp_path, monkeypatch):
    monkeypatch.setattr(provenance, "_ROOT", tmp_path)
    provenance.source_revision.cache_clear()
    try:
        assert provenance.source_revision() == {"commit": None, "dirty": None}
    finally:
        provenance.source_revision.cache_clear()
