"""``python -m barrel_lib.book``: build the book (``barrel_lib.report.book``)."""

from barrel_lib.report.book import main

if __name__ == "__main__":
    main()
