# The one error type every command raises; front ends turn it into their format.


class CommandError(Exception):
    # status follows HTTP so every front end can classify the same way:
    # 400 bad input, 409 refused in this state, 502 bad servo reply, 504 no reply.
    # str() is the message (the exception's only argument).
    def __init__(self, message, status=400):
        super().__init__(message)
        self.message = message
        self.status = status
