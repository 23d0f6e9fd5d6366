"""What every web-facing part of the console shares: who may connect, how often, and
text made safe for the page.

  origin.py    which Origin and Host headers a server accepts (the console's own pages)
  limits.py    token buckets: messages per connection, sign-in tries per tab and address
  escape.py    user- and file-supplied text escaped before it reaches markdown or HTML
  viser_guard.py  the checks above put into viser's WebSocket server (it has no hooks)
  ports.py     a port taken is an error, never a silent move; free ports for tests and benches
"""
