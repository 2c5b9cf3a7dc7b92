"""What a person reads: the HTML report (report), the methods page (methods_page), the
Markdown summary (summary), the figures, the causes of each difference, and the pieces
every page shares (html: one jinja2 skeleton; numbers: one formatter)."""
