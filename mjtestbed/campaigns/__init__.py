"""Validation campaigns: search a scenario space for SUT failures and estimate their probability."""
