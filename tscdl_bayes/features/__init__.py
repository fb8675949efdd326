"""Visual features z(t) from video (paper Section IV-A): frames -> CNN / SIFT -> encoding -> reduction."""

from tscdl_bayes.features.pipeline import FeatureResult, extract_features, features_for_run
from tscdl_bayes.features.settings import FeatureSettings

__all__ = ["FeatureSettings", "FeatureResult", "extract_features", "features_for_run"]
