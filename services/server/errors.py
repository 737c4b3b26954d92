"""What the service refuses: an error with the HTTP status it is answered with, for the coordinator
and the rooms beside it (the door, the dashboard's pictures), which the app turns into a JSON Problem."""


class ServiceError(Exception):
    """A request the coordinator refuses; ``detail`` starts with the field it is about."""

    def __init__(self, status_code: int, detail: str) -> None:
        super().__init__(detail)
        self.status_code = status_code
        self.detail = detail
