"""Identification of joint models from logs: the seed's chapter 7 and the discrepancy workflow."""

from planner.ident.chapter7 import Chapter7Result, identify_chapter7
from planner.ident.discrepancy import DiscrepancyResult, diagnose_dataset
from planner.ident.example import make_example_dataset
from planner.ident.logs import JointDataset, Run, read_dataset

__all__ = [
    "Chapter7Result",
    "DiscrepancyResult",
    "JointDataset",
    "Run",
    "diagnose_dataset",
    "identify_chapter7",
    "make_example_dataset",
    "read_dataset",
]
