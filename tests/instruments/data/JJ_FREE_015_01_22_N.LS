/PROG  JJ_free_015_01_22_N
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "";
CREATE		= DATE 01-09-14  TIME 08:21:00;
MODIFIED	= DATE 01-11-06  TIME 03:48:32;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 167;
MEMORY_SIZE	= 10823;
PROTECT		= READ_WRITE;
TCD:  STACK_SIZE	= 0,
      TASK_PRIORITY	= 50,
      TIME_SLICE	= 0,
      BUSY_LAMP_OFF	= 0,
      ABORT_REQUEST	= 0,
      PAUSE_REQUEST	= 0;
DEFAULT_GROUP	= 1,*,*,*,*;
CONTROL_CODE	= 00000000 00000000;
/APPL

AUTO_SINGULARITY_HEADER;
  ENABLE_SINGULARITY_AVOIDANCE   : TRUE;

  AUTOZONE_INTERFERENCE_AVOID;
    AUTOZONE_ENABLED         : FALSE;
    AUTOZONE_SCHEDULE_NUMBER : 1;
/MN
   1:  TIMER[1]=RESET ;
   2:  TIMER[1]=START ;
   3:  UTOOL_NUM=5 ;
   4:  UFRAME_NUM=1 ;
   5:L P[1] 38deg/sec CNT100   ;
   6:L P[2] 52deg/sec CNT100   ;
   7:L P[3] 47deg/sec CNT100   ;
   8:L P[4] 31deg/sec CNT100   ;
   9:  TIMER[1]=STOP ;
/POS
P[1]{
   GP1:
	UF : 0, UT : 5,	J1 =   10.400000  deg,	J2 =  15.600000  deg,	J3 =  -20.300000  deg,
	J4 =     0.500000 deg,	J5 =   -60.200000 deg,	J6 =  30.800000 deg
};
P[2]{
   GP1:
	UF : 0, UT : 5,	J1 =   11.000000  deg,	J2 =  16.400000  deg,	J3 =  -20.900000  deg,
	J4 =     1.200000 deg,	J5 =   -60.500000 deg,	J6 =  31.900000 deg
};
P[3]{
   GP1:
	UF : 0, UT : 5,	J1 =   11.800000  deg,	J2 =  17.100000  deg,	J3 =  -21.600000  deg,
	J4 =     2.000000 deg,	J5 =   -60.900000 deg,	J6 =  33.100000 deg
};
P[4]{
   GP1:
	UF : 0, UT : 5,	J1 =   12.500000  deg,	J2 =  17.500000  deg,	J3 =  -22.000000  deg,
	J4 =     2.600000 deg,	J5 =   -61.200000 deg,	J6 =  34.000000 deg
};
/END
