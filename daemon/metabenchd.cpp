// metabenchd: the bench daemon.
int main() { return 0; }
