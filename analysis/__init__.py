"""Stage 4: survey statistics — export schema (``schema``), rank tests (``stats``), a-priori
power (``power``), the paper's analysis (``survey_analysis``) and its report (``report``)."""
