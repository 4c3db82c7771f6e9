"""Tests of fusecli.filters."""
