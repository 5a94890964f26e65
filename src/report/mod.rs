//! Report pages (PNG) and their index.html for analyses and studies.
