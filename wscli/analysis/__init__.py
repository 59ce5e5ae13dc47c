"""Measures of a swept workspace: symmetry and singularity maps (after ``wscli.sweep``)."""
