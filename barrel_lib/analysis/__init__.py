"""Analysis: the content-addressed cell cache and tables (``results``), the paper's tables from the shipped agents
(``tables``), the beyond-the-paper chapters (``beyond``) and their intervals (``uncertainty``)."""
