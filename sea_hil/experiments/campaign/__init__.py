"""``sea-hil experiment campaign``: the safety layer attacked by policy families, judged on the truth."""
