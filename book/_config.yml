title: "BARReL, replicated"
author: "The BARReL replication"
copyright: "2026"
only_build_toc_files: true
execute:
  execute_notebooks: "off"   # pages are notebooks papermill already executed (python -m barrel_lib.book)
sphinx:
  config:
    html_show_copyright: false
    smartquotes: false  # keep "--" in the printed train commands as typed
    suppress_warnings: ["myst.header", "mystnb.unknown_mime_type"]
    nb_merge_streams: true
    nb_output_stderr: remove  # progress bars and warnings stay out of the pages
    nb_render_markdown_format: myst  # Markdown outputs hold pipe tables
html:
  use_repository_button: false
  home_page_in_navbar: true
