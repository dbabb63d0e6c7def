"""Textual operator interface (talks only to humrep_lab.session)."""
