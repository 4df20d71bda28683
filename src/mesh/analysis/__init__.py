"""Statistics of the MESH user study (paper §VI-B, §VII) over tidy pandas tables.

Entry points: :func:`mesh.analysis.report.analyze` and :func:`mesh.analysis.report.analyze_db`;
the building blocks are plain functions in :mod:`~mesh.analysis.anova`,
:mod:`~mesh.analysis.exclusions`, :mod:`~mesh.analysis.measures` and :mod:`~mesh.analysis.preference`.
Heavy imports (pingouin, matplotlib) happen in the submodules, not here.
"""

from mesh.analysis.errors import AnalysisError

__all__ = ["AnalysisError"]
